"""Figures of a hardware run: measured vs nominal joints (paper Fig. 10) and motor loads (Fig. 11)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from reachboom_gym.backends.dynamixel.runner import read_log, read_plan_csv
from reachboom_gym.plotting import save_figure

JOINT_LABELS = (r"$\theta_1$ [rad]", r"$\theta_2$ [rad]", r"$d_3$ [m]")
MOTOR_LABELS = ("shoulder 1 ($\\theta_1$)", "shoulder 2 ($\\theta_2$)", "boom deployer ($d_3$)")


def plot_hardware(log_path: str | Path, out_png: str | Path, plan_path: str | Path | None = None) -> Path:
    """Two rows of three panels: joints measured (and nominal, if a plan is given) and loads (%).

    Args:
        log_path: the backend's CSV log.
        out_png: output PNG path.
        plan_path: optional nominal plan CSV (``runner.save_plan_csv``); time 0 = first step.

    Returns:
        The PNG path.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    log = read_log(log_path)
    steps = log["step"] >= 1
    t0 = log["t"][steps][0] if np.any(steps) else log["t"][0]
    t = log["t"] - t0
    fig, axes = plt.subplots(2, 3, figsize=(13, 6.5), sharex=True)
    plan = read_plan_csv(plan_path) if plan_path is not None else None
    for k in range(3):
        ax = axes[0, k]
        ax.plot(t, log[f"q_{k}"], label="measured", color="C0")
        if plan is not None:
            ax.plot(plan["t"], plan[f"q_{k}"], "--", label="nominal (SCP)", color="C1")
        ax.set_ylabel(JOINT_LABELS[k])
        ax.grid(alpha=0.3)
        axl = axes[1, k]
        axl.plot(t, 100.0 * log[f"load_{k}"], color="C2")
        axl.set_ylabel("load [% of stall]")
        axl.set_title(MOTOR_LABELS[k], fontsize=9)
        axl.set_xlabel("time [s]")
        axl.grid(alpha=0.3)
    axes[0, 0].legend(loc="best", fontsize=8)
    fig.suptitle("Hardware run: joints measured vs nominal (top), motor loads (bottom)")
    fig.tight_layout()
    return save_figure(fig, out_png)


def plot_timing(
    log_path: str | Path, out_png: str | Path, period: float | None = None, floor: np.ndarray | None = None
) -> Path:
    """Histograms of a backend log's loop timing: period jitter, lateness, read and write latency.

    Args:
        log_path: the backend's CSV log (control-loop cycles; reset cycles included).
        out_png: output PNG path.
        period: nominal loop period, s (default: the median cycle-start interval).
        floor: optional jitter samples (s) of the bare deadline wait on the same machine
            (``benchmarks.hardware.deadline_floor``-style), drawn over the loop's jitter.

    Returns:
        The PNG path.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    log = read_log(log_path)
    starts = log["t_cycle"] if "t_cycle" in log else log["t"]
    d = np.diff(starts)
    nominal = period if period is not None else float(np.median(d))
    series = {
        "period jitter |dt - T| [ms]": np.abs(d - nominal) * 1e3,
        "lateness after the slot [ms]": log["lateness_s"] * 1e3,
        "sync read latency [ms]": log["read_s"] * 1e3,
        "sync write latency [ms]": log["write_s"] * 1e3,
    }
    fig, axes = plt.subplots(1, 4, figsize=(15, 3.6))
    for ax, (label, x) in zip(axes, series.items(), strict=True):
        hi = max(float(np.max(x)) if x.size else 1.0, 1e-3)
        bins = np.logspace(-3, np.log10(hi * 1.01), 40)
        ax.hist(np.maximum(x, 1e-3), bins=bins, color="C0", alpha=0.8, label="loop")
        if floor is not None and label.startswith("period"):
            fl = np.maximum(np.asarray(floor) * 1e3, 1e-3)
            ax.hist(fl, bins=bins, histtype="step", color="C3", label="floor (no I/O)")
            ax.legend(fontsize=8)
        ax.set_xscale("log")
        ax.set_yscale("log")
        p50, p99 = np.percentile(x, [50, 99]) if x.size else (0.0, 0.0)
        ax.set_title(f"{label}\np50 {p50:.3g}, p99 {p99:.3g}, max {hi:.3g}", fontsize=9)
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("cycles")
    fig.suptitle(f"Loop timing, {starts.size} cycles, nominal period {nominal * 1e3:.3g} ms", fontsize=10)
    fig.tight_layout()
    return save_figure(fig, out_png)
