"""Studies built on the library: the paper reproduction, the robustness study, RL training and MPC
distillation, the benchmark suites, reports, plots and the demo.

``studies`` imports :mod:`reachboom_gym` and :mod:`policies`; neither of them imports ``studies``
(``tests/test_layering.py`` walks the imports and fails on an upward edge). Scripts in ``scripts/`` are
thin command lines over these modules.
"""
