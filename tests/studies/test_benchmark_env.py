"""The env benchmark suite runs on the small budget and reports rates and ratios (no timing asserts)."""

from __future__ import annotations

import pytest

from studies.benchmarks import load_suite, suite_names


@pytest.mark.slow
def test_env_suite_small() -> None:
    assert "env" in suite_names()
    rows = load_suite("env")("small")
    names = [r["name"] for r in rows]
    assert len(rows) == 6 and any("ratio" in n and "Pendulum" in n for n in names)
    for r in rows:
        assert r["suite"] == "env" and r["value"] > 0
    assert rows[0]["mean_episode_steps"] > 1 and rows[3]["resets_per_step"] >= 0
