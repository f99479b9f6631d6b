"""The RL Zoo hyperparameter files of the RL baselines, shipped as package data.

``python -m studies.hyperparams sac`` prints the installed path of ``sac.yml`` (``ppo`` for ``ppo.yml``;
``sac_her`` is an entry of ``sac.yml``), for RL Zoo's own command line::

    python -m rl_zoo3.train --algo sac --env ReachBoom-v0 --gym-packages reachboom_gym \\
        --conf-file "$(python -m studies.hyperparams sac)"

The YAML's wrappers (``studies.training.ActionRepeat``, ...) are imported by RL Zoo from the installed
``studies`` package, so this works from a wheel as well as from a checkout.
"""

from __future__ import annotations

from pathlib import Path

#: This folder (``studies/hyperparams`` of the installed package).
HYPERPARAMS_DIR = Path(__file__).resolve().parent

#: Algorithm -> YAML file in :data:`HYPERPARAMS_DIR` (``sac_her`` is the ``ReachBoomGoal-v0`` entry of
#: ``sac.yml``); the same table as ``studies.training.ALGORITHMS``.
FILES: dict[str, str] = {"ppo": "ppo.yml", "sac": "sac.yml", "sac_her": "sac.yml"}


def conf_file(algo: str) -> Path:
    """The installed YAML for ``algo`` (``ppo``, ``sac`` or ``sac_her``)."""
    if algo not in FILES:
        raise ValueError(f"unknown algo {algo!r}; accepted: {sorted(FILES)}")
    return HYPERPARAMS_DIR / FILES[algo]
