"""Figures of evaluated episodes (matplotlib, headless): end-effector paths, joints, control efforts."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from policies.evaluation import EpisodeRecord
from reachboom_gym.plotting import save_figure

JOINT_LABELS = (r"$\theta_1$ (rad)", r"$\theta_2$ (rad)", r"$d_3$ (m)")
#: Line styles by record, so identical trajectories (open loop vs MPC in a perfect simulator) stay visible.
STYLES = ("-", "--", "-.", ":")


def _pyplot():  # noqa: ANN202 - matplotlib's module
    import matplotlib

    if matplotlib.get_backend().lower() not in ("agg", "pdf", "svg"):
        matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _need(records: Sequence[EpisodeRecord]) -> None:
    if not records:
        raise ValueError("no episodes to plot")
    for r in records:
        if r.states is None or r.p_ee is None or r.requested is None:
            raise ValueError(
                f"episode of {r.policy!r} has no trajectory (evaluate with keep_trajectories=True)"
            )


def plot_paths_3d(records: Sequence[EpisodeRecord], path: str | Path, title: str = "") -> Path:
    """3-D end-effector paths (m) of the records, with start and goal; saved as PNG at ``path``."""
    _need(records)
    plt = _pyplot()
    fig = plt.figure(figsize=(6.4, 5.6))
    ax = fig.add_subplot(projection="3d")
    for i, r in enumerate(records):
        p = r.p_ee
        assert p is not None
        ax.plot(p[:, 0], p[:, 1], p[:, 2], label=r.policy, lw=1.8, ls=STYLES[i % len(STYLES)])
    p0 = records[0].p_ee[0]  # type: ignore[index]
    ax.scatter(*p0, color="k", marker="o", s=30, label="start")
    if records[0].goal is not None:
        ax.scatter(*records[0].goal, color="r", marker="*", s=120, label="goal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    ax.set_title(title or "End-effector paths")
    ax.legend(loc="upper left", fontsize=8)
    return _save(fig, path)


def plot_joints(
    records: Sequence[EpisodeRecord], dt: float, path: str | Path, q_goal: np.ndarray | None = None
) -> Path:
    """Joint positions over time (s) of the records, one panel per joint; saved as PNG."""
    _need(records)
    plt = _pyplot()
    fig, axes = plt.subplots(3, 1, figsize=(7.0, 7.0), sharex=True)
    for i, r in enumerate(records):
        xs = r.states
        assert xs is not None
        t = dt * np.arange(xs.shape[0])
        for j, ax in enumerate(axes):
            ax.plot(t, xs[:, j], label=r.policy, lw=1.6, ls=STYLES[i % len(STYLES)])
    for j, ax in enumerate(axes):
        if q_goal is not None:
            ax.axhline(q_goal[j], color="k", ls=":", lw=1.0, label="goal" if j == 0 else None)
        ax.set_ylabel(JOINT_LABELS[j])
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    axes[-1].set_xlabel("time (s)")
    fig.suptitle("Joint trajectories")
    return _save(fig, path)


def plot_efforts(
    records: Sequence[EpisodeRecord],
    dt: float,
    u_max: Sequence[float],
    path: str | Path,
    units: Sequence[str],
) -> Path:
    """Requested control inputs over time, limits dashed; symmetric-log axis so PD's peaks fit."""
    _need(records)
    plt = _pyplot()
    fig, axes = plt.subplots(3, 1, figsize=(7.0, 7.0), sharex=True)
    for i, r in enumerate(records):
        us = r.requested
        assert us is not None
        t = dt * np.arange(us.shape[0])
        for j, ax in enumerate(axes):
            ax.step(t, us[:, j], where="post", label=r.policy, lw=1.4, ls=STYLES[i % len(STYLES)])
    peaks = np.max([np.max(np.abs(r.requested), axis=0) for r in records], axis=0)  # type: ignore[arg-type]
    for j, ax in enumerate(axes):
        ax.axhline(u_max[j], color="k", ls="--", lw=1.0, label="limit" if j == 0 else None)
        ax.axhline(-u_max[j], color="k", ls="--", lw=1.0)
        ax.set_yscale("symlog", linthresh=u_max[j], linscale=2.0)
        ticks = [0.0, u_max[j]]
        while ticks[-1] * 10 <= max(peaks[j], u_max[j]) * 1.0001:
            ticks.append(ticks[-1] * 10)
        ticks = sorted({*ticks, *(-t for t in ticks)})
        ax.set_yticks(ticks)
        ax.set_yticklabels([f"{t:.3g}" for t in ticks])
        ax.set_ylabel(f"$u_{j + 1}$ ({units[j]})")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    axes[-1].set_xlabel("time (s)")
    fig.suptitle("Control efforts (requested; linear inside the limits, log beyond)")
    return _save(fig, path)


def _save(fig: object, path: str | Path) -> Path:
    fig.tight_layout()  # type: ignore[attr-defined]
    return save_figure(fig, path, dpi=120)
