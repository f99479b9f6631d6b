"""Plan the paper's rock-grasp motion with SCP and play it open loop on the motors (or the emulator).

Start [0, 0, 0.15] m -> goal [-0.01, -0.07, 0.95] m (paper §6). Usage:
``python scripts/play_plan.py --port /dev/ttyUSB0 --home [--config FILE] [--horizon 10] [--out DIR]`` or
``python scripts/play_plan.py --emulate`` (``--home``: after a power-up, the boom retracted to the
config's home_length).
Writes the nominal plan (CSV), the measured log (CSV), Fig. 10-11 style PNG, and prints a table.
"""

from __future__ import annotations

import contextlib

import numpy as np

from policies.open_loop import OpenLoopPolicy
from policies.scp import ScpConfig, SCPPlanner
from reachboom_gym.cli import OneLineParser, error_line, missing_extra
from reachboom_gym.config import ROCK_GRASP_GOAL, ROCK_GRASP_INIT
from reachboom_gym.model import inverse_kinematics

PROG = "play_plan.py"


def main(argv: list[str] | None = None) -> int:
    try:
        from reachboom_gym.backends.dynamixel.backend import HardwareError
        from reachboom_gym.backends.dynamixel.plots import plot_hardware
        from reachboom_gym.backends.dynamixel.runner import (
            ROCK_GRASP_OPTIONS,
            add_hardware_args,
            cli_hardware_env,
            read_log,
            run_episode,
            save_plan_csv,
        )
    except ModuleNotFoundError as e:
        return missing_extra(PROG, e)
    ap = OneLineParser(prog=PROG, description=__doc__.splitlines()[0])
    add_hardware_args(ap)
    ap.add_argument("--horizon", type=float, default=10.0, help="plan duration, s (paper: 10)")
    ap.add_argument("--extra-steps", type=int, default=20, help="steps played after the plan (holding)")
    args = ap.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    log = args.out / "play_plan.csv"
    if not args.horizon > 0 or args.extra_steps < 0:
        return error_line(
            PROG,
            f"--horizon must be > 0 s and --extra-steps >= 0, got {args.horizon!r}, {args.extra_steps!r}",
        )
    with contextlib.ExitStack() as stack:
        # play the plan's own velocity profile (commands clamped as they leave), as the paper did
        try:
            _, env = cli_hardware_env(stack, args, log, integrate_from="reference")
        except (ValueError, HardwareError) as e:
            return error_line(PROG, e)
        n = int(round(args.horizon / args.dt))
        planner = SCPPlanner(ScpConfig.from_env_config(env.unwrapped.config, N=n))
        q0, qg = (
            inverse_kinematics(np.asarray(ROCK_GRASP_INIT)),
            inverse_kinematics(np.asarray(ROCK_GRASP_GOAL)),
        )
        plan = planner.plan(np.concatenate((q0, np.zeros(3))), np.concatenate((qg, np.zeros(3))))
        if plan.status != "converged":
            print(f"SCP plan did not converge ({plan.status}); playing its best iterate anyway")
        plan_csv = save_plan_csv(plan.states, plan.inputs, args.dt, args.out / "rock_grasp_plan.csv")
        res = run_episode(env, OpenLoopPolicy(planner, plan=plan), ROCK_GRASP_OPTIONS, n + args.extra_steps)
    png = plot_hardware(log, args.out / "play_plan.png", plan_csv)
    meas = read_log(log)
    end = np.array([meas[f"q_{k}"][-1] for k in range(3)])
    print(f"{'plan':<12} {'iters':>5} {'success':<8} {'steps':>5} {'dist [m]':>9}   final joints vs nominal")
    print(
        f"{plan.status:<12} {plan.iterations:>5} {res.success!s:<8} {res.steps:>5} "
        f"{res.final_distance:>9.4f}   {np.round(end, 4).tolist()} vs "
        f"{np.round(plan.states[-1, :3], 4).tolist()}"
    )
    if res.error:
        print(f"stopped by a hardware fault: {res.error}")
    print(f"plan: {plan_csv}\nlog: {log}\nfigure: {png}")
    return 0 if res.error is None else 1


if __name__ == "__main__":
    raise SystemExit(main())
