"""Run a policy on the boom's motors (or on the emulator) for the rock-grasp task, trial after trial.

Usage::

    python scripts/run_hardware.py --emulate --policy mpc --episodes 3
    python scripts/run_hardware.py --port /dev/ttyUSB0 --home --policy mpc --episodes 10

``--emulate`` starts an emulator of the config's motors on a pseudo-terminal and uses it instead of a
port. After a power-up the boom's multi-turn position is lost: retract it to the config's
``home_length`` and pass ``--home``. Each trial resets to the rock-grasp start (the reset recovers a
Bus Watchdog that tripped during a pause) and runs the policy; a row per trial is printed (success,
final error, times, retries, watchdog recoveries, fault). Writes into ``--out`` (default
``out/hardware``): the backend's per-cycle log ``run_<policy>.csv``, the trials ``run_<policy>_trials.csv``
and a JSON summary ``run_<policy>.json``. Exit status: 0 all trials ran, 1 a hardware fault stopped
them, 2 a bad option, config or port (one line on stderr).
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import json
import sys
import time
from pathlib import Path
from typing import Any

PROG = "run_hardware.py"
TRIAL_COLUMNS = (
    "trial",
    "success",
    "final_error_m",
    "steps",
    "reset_s",
    "episode_s",
    "retries",
    "watchdog_recoveries",
    "fault",
)


def _count(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an integer >= 1, got {text!r}") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {v}")
    return v


def _seconds(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number of seconds >= 0, got {text!r}") from None
    if not 0 <= v < float("inf"):
        raise argparse.ArgumentTypeError(f"must be >= 0 s, got {text!r}")
    return v


def _trial_row(k: int, res: Any) -> dict[str, Any]:
    return {
        "trial": k,
        "success": res.success,
        "final_error_m": res.final_distance,
        "steps": res.steps,
        "reset_s": res.reset_time,
        "episode_s": res.wall_time,
        "retries": res.retries,
        "watchdog_recoveries": sum(e in ("watchdog", "reset:watchdog") for e in res.events),
        "fault": res.error or "",
    }


def _print_row(row: dict[str, Any]) -> None:
    print(
        f"{row['trial']:>5} {row['success']!s:<8} {1e3 * row['final_error_m']:>9.1f} {row['steps']:>5} "
        f"{row['reset_s']:>7.1f} {row['episode_s']:>9.1f} {row['retries']:>7} "
        f"{row['watchdog_recoveries']:>8}  "
        f"{row['fault'] or '-'}",
        flush=True,
    )


def _latency_note(port: str | None) -> None:
    from reachboom_gym.backends.dynamixel.latency import latency_timer_advice

    advice = latency_timer_advice(port) if port else None
    if advice:
        print(f"note: {advice}")


def _trials(args: argparse.Namespace, env: Any, policy: Any) -> list[dict[str, Any]]:
    from reachboom_gym.backends.dynamixel.runner import ROCK_GRASP_OPTIONS, run_episode

    rows: list[dict[str, Any]] = []
    print(
        f"{'trial':>5} {'success':<8} {'err [mm]':>9} {'steps':>5} {'reset':>7} {'episode':>9} "
        f"{'retries':>7} {'watchdog':>8}  fault"
    )
    for k in range(1, args.episodes + 1):
        res = run_episode(env, policy, ROCK_GRASP_OPTIONS, args.max_steps, progress=False)
        rows.append(_trial_row(k, res))
        _print_row(rows[-1])
        if res.error is not None:
            break  # the backend stopped safely (torque off): no more trials on this run
        if k < args.episodes and args.pause > 0:
            time.sleep(args.pause)
    return rows


def _write_outputs(args: argparse.Namespace, rows: list[dict[str, Any]], log: Path, period: float) -> Path:
    from reachboom_gym.backends.dynamixel.runner import summarize_log

    trials_csv = args.out / f"run_{args.policy}_trials.csv"
    with open(trials_csv, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=TRIAL_COLUMNS)
        w.writeheader()
        w.writerows(rows)
    try:
        timing: dict[str, float] = summarize_log(log, period=period)
    except ValueError:  # no control cycle ran (the first reset failed)
        timing = {}
    ok = [r for r in rows if r["success"]]
    summary = {
        "policy": args.policy,
        "episodes_requested": args.episodes,
        "episodes_run": len(rows),
        "successes": len(ok),
        "final_error_m": [r["final_error_m"] for r in rows],
        "watchdog_recoveries": sum(r["watchdog_recoveries"] for r in rows),
        "error": next((r["fault"] for r in rows if r["fault"]), None),
        "trials": rows,
        **timing,
    }
    (args.out / f"run_{args.policy}.json").write_text(json.dumps(summary, indent=2))
    print(
        f"{len(ok)}/{len(rows)} trials reached the goal; loop jitter p99 "
        f"{1e3 * timing.get('jitter_p99_s', float('nan')):.3f} ms, "
        f"cycle {1e3 * timing.get('cycle_median_s', float('nan')):.3f} ms"
    )
    return trials_csv


def main(argv: list[str] | None = None) -> int:
    from reachboom_gym.cli import OneLineParser

    ap = OneLineParser(prog=PROG, description=__doc__.splitlines()[0])
    try:
        from policies.registry import make_policy, policy_names
        from reachboom_gym.backends.dynamixel.backend import HardwareError
        from reachboom_gym.backends.dynamixel.runner import add_hardware_args, cli_hardware_env
    except ModuleNotFoundError as e:
        from reachboom_gym.cli import missing_extra

        return missing_extra(PROG, e)
    from reachboom_gym.cli import error_line

    add_hardware_args(ap)
    ap.add_argument("--policy", default="mpc", choices=policy_names())
    ap.add_argument("--max-steps", type=_count, default=150, help="steps per trial (default 150 = 15 s)")
    ap.add_argument("--episodes", type=_count, default=1, help="trials in a row (the paper ran 10)")
    ap.add_argument("--pause", type=_seconds, default=0.0, help="seconds between trials (default 0)")
    args = ap.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    log = args.out / f"run_{args.policy}.csv"
    with contextlib.ExitStack() as stack:
        try:
            cfg, env = cli_hardware_env(stack, args, log)
            policy = make_policy(args.policy, env)
        except (ValueError, HardwareError) as e:
            return error_line(PROG, e)
        except RuntimeError as e:  # the emulator did not start
            return error_line(PROG, e)
        _latency_note(None if args.emulate else cfg.port if args.port is None else args.port)
        rows = _trials(args, env, policy)
    trials_csv = _write_outputs(args, rows, log, 1.0 / cfg.rate_hz)
    print(f"log: {log}\ntrials: {trials_csv}")
    fault = next((r["fault"] for r in rows if r["fault"]), None)
    if fault:
        print(f"stopped by a hardware fault (torque off): {fault}", file=sys.stderr)
    return 0 if fault is None else 1


if __name__ == "__main__":
    raise SystemExit(main())
