"""Plot a hardware log: measured vs nominal joints (paper Fig. 10) and motor loads (Fig. 11), PNG.

Usage: ``python scripts/plot_hardware.py LOG.csv [--plan PLAN.csv] [--out FIG.png] [--timing]``;
``--timing`` also writes ``FIG_timing.png``: histograms of the loop's jitter, lateness and latencies.
"""

from __future__ import annotations

from pathlib import Path

from reachboom_gym.backends.dynamixel.plots import plot_hardware, plot_timing
from reachboom_gym.backends.dynamixel.runner import read_log, summarize_log
from reachboom_gym.cli import OneLineParser, error_line

PROG = "plot_hardware.py"


def main(argv: list[str] | None = None) -> int:
    ap = OneLineParser(prog=PROG, description=__doc__.splitlines()[0])
    ap.add_argument("log", type=Path, help="the backend's CSV log")
    ap.add_argument("--plan", type=Path, default=None, help="nominal plan CSV (from play_plan.py)")
    ap.add_argument("--out", type=Path, default=None, help="PNG path (default: next to the log)")
    ap.add_argument("--timing", action="store_true", help="also plot loop-timing histograms")
    args = ap.parse_args(argv)
    for name, path in (("log", args.log), ("--plan", args.plan)):
        if path is not None and not path.is_file():
            return error_line(PROG, f"{name} {str(path)!r} not found")
    out = args.out or args.log.with_suffix(".png")
    try:
        png = plot_hardware(args.log, out, args.plan)
    except (ValueError, KeyError) as e:
        return error_line(PROG, f"{args.log} is not a backend log with control-loop samples: {e}")
    log = read_log(args.log)
    print(f"{'samples':>8} {'duration [s]':>13} {'max |load| [%]':>15}")
    loads = max(abs(log[f"load_{k}"]).max() for k in range(3))
    print(f"{log['t'].size:>8} {log['t'][-1] - log['t'][0]:>13.2f} {100 * loads:>15.1f}")
    print(f"figure: {png}")
    if args.timing:
        tpng = plot_timing(args.log, out.with_name(out.stem + "_timing.png"))
        t = summarize_log(args.log)
        print(f"{'period [ms]':>12} {'jitter p50 [ms]':>16} {'jitter p99 [ms]':>16} {'late > 2 ms':>12}")
        print(
            f"{1e3 * t['period_s']:>12.3f} {1e3 * t['jitter_p50_s']:>16.3f} {1e3 * t['jitter_p99_s']:>16.3f}"
            f" {100 * t['late_2ms_frac']:>11.1f}%"
        )
        print(f"timing figure: {tpng}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
