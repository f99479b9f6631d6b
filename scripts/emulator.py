"""Start the Dynamixel Protocol 2.0 emulator of the boom's three XL430s and print its port.

Usage: ``python scripts/emulator.py [--config FILE] [--q0 T1 T2 D3] [--model-timing] [--duration S]
[--factory]``. Then point the hardware scripts at the printed port, e.g.
``python scripts/run_hardware.py --port /dev/pts/3 --home --policy mpc`` (a fresh emulator is a freshly
powered boom: its multi-turn count is lost, hence ``--home``). ``--factory``: three motors as they
leave the factory (all ID 1, 57600 baud), for ``scripts/setup_motors.py``. Ctrl-C stops it.
"""

from __future__ import annotations

from reachboom_gym.backends.dynamixel.config import DynamixelConfig, prototype_config_path
from reachboom_gym.backends.emulator.bus import FACTORY_MOTORS
from reachboom_gym.backends.emulator.server import serve
from reachboom_gym.cli import OneLineParser, error_line

PROG = "emulator.py"


def main(argv: list[str] | None = None) -> int:
    ap = OneLineParser(prog=PROG, description=__doc__.splitlines()[0])
    ap.add_argument(
        "--config", default=str(prototype_config_path()), help="hardware TOML (IDs, calibrations)"
    )
    ap.add_argument("--q0", type=float, nargs=3, default=(0.0, 0.0, 0.15), help="start joints [rad rad m]")
    ap.add_argument(
        "--model-timing", action="store_true", help="add serial transfer time at the config's baud"
    )
    ap.add_argument("--duration", type=float, default=None, help="stop after this many seconds")
    ap.add_argument(
        "--factory", action="store_true", help="motors at factory defaults (all ID 1, 57600 baud)"
    )
    args = ap.parse_args(argv)
    if args.duration is not None and not args.duration > 0:
        return error_line(PROG, f"--duration must be > 0 s, got {args.duration!r}")
    try:
        cfg = DynamixelConfig.from_toml(args.config)
    except ValueError as e:
        return error_line(PROG, e)

    def ready(port: str) -> None:
        print(f"emulator port: {port}", flush=True)
        if args.factory:
            print("motors: three at factory defaults (all ID 1, 57600 baud)", flush=True)
        else:
            print(f"motors {list(cfg.ids)} at {cfg.baudrate} baud; q0 = {list(args.q0)}", flush=True)
            print(f"e.g.: python scripts/run_hardware.py --port {port} --home --policy mpc", flush=True)

    motors = FACTORY_MOTORS if args.factory else None
    stats = serve(cfg, None, args.model_timing, args.q0, args.duration, ready, motors)
    print(f"{'packets':<10} {'replies':<10} {'bad_crc':<10} bytes_in/out")
    print(
        f"{stats['packets']:<10} {stats['replies']:<10} {stats['bad_crc']:<10} "
        f"{stats['bytes_in']}/{stats['bytes_out']}"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
