"""Run a policy on the boom's motors (or on the emulator) for the rock-grasp task; log and summarise.

Usage: ``python scripts/run_hardware.py --port /dev/ttyUSB0 --config xl430_prototype.toml --policy mpc``
(``--emulate`` starts an emulator and uses its port instead). Writes the backend's CSV log and a JSON
summary into ``--out``, and prints a table.
"""

from __future__ import annotations

import argparse
import contextlib
import json

from policies.registry import make_policy, policy_names
from reachboom_gym.backends.dynamixel.runner import (
    ROCK_GRASP_OPTIONS,
    add_hardware_args,
    cli_hardware_env,
    run_episode,
    summarize_log,
)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_hardware_args(ap)
    ap.add_argument("--policy", default="mpc", choices=policy_names())
    ap.add_argument("--max-steps", type=int, default=150)
    args = ap.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    log = args.out / f"run_{args.policy}.csv"
    with contextlib.ExitStack() as stack:
        cfg, env = cli_hardware_env(stack, args, log)
        policy = make_policy(args.policy, env)
        res = run_episode(env, policy, ROCK_GRASP_OPTIONS, args.max_steps)
    timing = summarize_log(log, period=1.0 / cfg.rate_hz)
    summary = {
        "policy": args.policy,
        "success": res.success,
        "steps": res.steps,
        "final_distance_m": res.final_distance,
        "policy_time_median_s": res.policy_time_median,
        "error": res.error,
        **timing,
    }
    (args.out / f"run_{args.policy}.json").write_text(json.dumps(summary, indent=2))
    print(
        f"{'policy':<8} {'success':<8} {'steps':>5} {'dist [m]':>9} "
        f"{'jitter p99 [ms]':>16} {'cycle [ms]':>11}"
    )
    print(
        f"{args.policy:<8} {res.success!s:<8} {res.steps:>5} {res.final_distance:>9.4f} "
        f"{1e3 * timing['jitter_p99_s']:>16.3f} {1e3 * timing['cycle_median_s']:>11.3f}"
    )
    if res.error:
        print(f"stopped by a hardware fault: {res.error}")
    print(f"log: {log}")
    return 0 if res.error is None else 1


if __name__ == "__main__":
    raise SystemExit(main())
