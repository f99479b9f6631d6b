"""Set up the boom's XL430 bus: find the motors, give them their IDs, switch the baud rate, configure them.

Usage (the motors powered, torque off; the config is the TOML the backend will run with)::

    python scripts/setup_motors.py --port /dev/ttyUSB0 scan
    python scripts/setup_motors.py --port /dev/ttyUSB0 set-id 1 3      # one motor: its ID 1 -> 3
    python scripts/setup_motors.py --port /dev/ttyUSB0 configure --write-config my_boom.toml
    python scripts/setup_motors.py --port /dev/ttyUSB0 latency

``scan`` pings every ID at every baud rate the SDK opens (9600 .. 4 Mbaud; ~10 s) and shows what it
finds: model, firmware, ID, baud rate, operating mode, torque, hardware errors. Motors leave the
factory all at ID 1, 57600 baud: connect them one at a time and give each the ID the config names
(``set-id``). ``configure`` takes the config's three motors wherever they answer, turns torque off,
switches them to ``--baud`` (default 1 000 000) and checks they answer there, writes the operating
mode (velocity), Velocity Limit, Return Delay Time and the Bus Watchdog from the config and reads them
back, sets the USB adapter's latency timer to 1 ms (or prints the one line that does), and prints the
``[bus] baudrate`` / ``[loop] rate_hz`` lines the config needs (``--write-config PATH``: a copy of the
config with them). ``latency`` only checks/sets the latency timer. Exit status: 0 done, 1 the bus is
not as the config needs (the output says what to do), 2 a bad option, config or port.
"""

from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path
from typing import Any

PROG = "setup_motors.py"
#: the loop rate suggested for the config after switching the baud rate (what the budget allows, at most)
SUGGESTED_RATE_HZ = 50.0


def _parser() -> argparse.ArgumentParser:
    from reachboom_gym.backends.dynamixel.config import prototype_config_path
    from reachboom_gym.cli import OneLineParser

    ap = OneLineParser(prog=PROG, description=__doc__.splitlines()[0])
    ap.add_argument("--port", required=True, help="serial device of the USB adapter, e.g. /dev/ttyUSB0")
    ap.add_argument("--config", default=str(prototype_config_path()), help="hardware TOML (IDs, limits)")
    ap.add_argument("--sysfs-root", type=Path, default=None, help=argparse.SUPPRESS)  # tests: a fake sysfs
    sub = ap.add_subparsers(dest="command", required=True)
    sub.add_parser("scan", help="find every motor at every baud rate")
    sid = sub.add_parser("set-id", help="give the motor with ID OLD the ID NEW (one motor connected)")
    sid.add_argument("old", type=_motor_id)
    sid.add_argument("new", type=_motor_id)
    sid.add_argument("--baud", type=_baud, default=None, help="its baud rate (default: look at every one)")
    conf = sub.add_parser("configure", help="switch the baud rate and configure the config's motors")
    conf.add_argument(
        "--baud", type=_baud, default=1_000_000, help="bus speed to switch to (default 1000000)"
    )
    conf.add_argument(
        "--write-config", type=Path, default=None, help="write a copy of the config with the new baud"
    )
    lat = sub.add_parser("latency", help="check the USB adapter's latency timer and set it to --ms")
    lat.add_argument("--ms", type=int, default=1, choices=range(1, 256), metavar="MS", help="default 1")
    return ap


def _motor_id(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a motor ID 0..252, got {text!r}") from None
    if not 0 <= v <= 252:
        raise argparse.ArgumentTypeError(f"must be a motor ID 0..252, got {v}")
    return v


def _baud(text: str) -> int:
    from reachboom_gym.backends.dynamixel.budget import SDK_BAUD_RATES

    try:
        v = int(text)
    except ValueError:
        v = -1
    if v not in SDK_BAUD_RATES:
        raise argparse.ArgumentTypeError(
            f"must be one of the XL430 baud rates the SDK opens {list(SDK_BAUD_RATES)}, got {text!r}"
        )
    return v


def _print_motors(motors: list[Any]) -> None:
    print(
        f"{'id':>4} {'baud':>8} {'model':<11} {'fw':>3} {'mode':<18} {'torque':>6} {'vel.limit':>9}  errors"
    )
    for m in motors:
        print(
            f"{m.id:>4} {m.baudrate:>8} {m.model_name:<11} {m.firmware:>3} {m.mode:<18} {m.torque:>6} "
            f"{m.velocity_limit:>9}  {', '.join(m.errors) or '-'}"
        )


def _scan(bus: Any, cfg: Any) -> int:
    from reachboom_gym.backends.dynamixel.scan import scan_bus

    print(f"scanning {bus.port.port_name} at every baud rate (broadcast ping)...", flush=True)
    motors, problems = scan_bus(bus)
    _print_motors(motors)
    for p in problems:
        print(f"problem: {p}")
    where = {m.id: m.baudrate for m in motors}
    want = {j.id: j.name for j in cfg.joints}
    missing = [f"{name} (id {i})" for i, name in want.items() if where.get(i) != cfg.baudrate]
    if not motors:
        if not problems:
            print(
                "no motor answers at any baud rate: check the 12 V supply and the cable (the USB adapter "
                "alone does not power them)"
            )
        return 1
    elsewhere = {where.get(i) for i in want}
    if missing and len(elsewhere) == 1 and None not in elsewhere:
        print(
            f"the config's motors answer at {elsewhere.pop()} baud, the config says {cfg.baudrate}: "
            "set [bus] baudrate (configure --write-config writes a copy of the config with it)"
        )
        return 1
    if missing:
        print(
            f"the config expects ids {sorted(want)} at {cfg.baudrate} baud; not there: {missing}. "
            "Give each motor its id (set-id, one motor connected at a time), then run configure"
        )
        return 1
    print(f"all of the config's motors answer at {cfg.baudrate} baud")
    return 0


def _set_id(bus: Any, old: int, new: int, baud: int | None) -> int:
    from reachboom_gym.backends.dynamixel.bus import BusError
    from reachboom_gym.backends.dynamixel.scan import scan_baud_rates, scan_ids

    found = scan_baud_rates(bus, [old]) if baud is None else ({baud: [old]} if _at(bus, baud, old) else {})
    if not found:
        print(f"no motor answers at id {old} at any baud rate (scan shows what is there)")
        return 1
    b = next(iter(found))
    bus.set_baudrate(b)
    if scan_ids(bus, [old]).get(old) == "collision":
        print(f"several motors answer at id {old} ({b} baud): connect only the one to renumber")
        return 1
    if old == new:
        print(f"the motor at {b} baud already has id {new}")
        return 0
    if scan_ids(bus, [new]):
        print(f"id {new} is taken at {b} baud: pick another, or renumber that motor first")
        return 1
    bus.write("Torque_Enable", old, 0)
    try:
        bus.write("ID", old, new)
    except BusError as e:  # a firmware that answers from the new ID: verified below
        if e.kind not in ("timeout", "corrupt"):
            raise
    ok = scan_ids(bus, [new]).get(new) == "ok" and not scan_ids(bus, [old])
    print(f"id {old} -> {new} at {b} baud: {'verified' if ok else 'FAILED (ping the new id to check)'}")
    return 0 if ok else 1


def _at(bus: Any, baud: int, dxl_id: int) -> bool:
    from reachboom_gym.backends.dynamixel.scan import scan_ids

    bus.set_baudrate(baud)
    return bool(scan_ids(bus, [dxl_id]))


def _switch_baud(bus: Any, cfg: Any, found: dict[int, int], baud: int) -> list[int]:
    """Torque off and Baud Rate(8) on each motor at its present baud; the IDs answering at ``baud`` after."""
    from reachboom_gym.backends.dynamixel.bus import BusError
    from reachboom_gym.backends.dynamixel.control_table import BAUD_RATES
    from reachboom_gym.backends.dynamixel.scan import scan_ids

    code = {v: k for k, v in BAUD_RATES.items()}[baud]
    for i in cfg.ids:
        bus.set_baudrate(found[i])
        bus.write("Torque_Enable", i, 0)
        if found[i] != baud:
            try:
                bus.write("Baud_Rate", i, code)
            except BusError as e:  # the reply may come at the new rate already: verified below
                if e.kind not in ("timeout", "corrupt"):
                    raise
    bus.set_baudrate(baud)
    return sorted(scan_ids(bus, cfg.ids))


def _write_and_verify(bus: Any, cfg: Any) -> list[str]:
    """Operating mode, limits, return delay and watchdog from the config, read back: mismatches."""
    from reachboom_gym.backends.dynamixel.control_table import OPERATING_MODES

    bad = []
    for j in cfg.joints:
        values = {
            "Operating_Mode": OPERATING_MODES["velocity"],
            "Velocity_Limit": j.velocity_limit_units(),
            "Return_Delay_Time": cfg.return_delay_us // 2,
            "Profile_Acceleration": j.profile_acceleration_units(),
            "Bus_Watchdog": 0,  # cleared; the backend arms it (cfg.bus_watchdog_units) once torque is on
        }
        for name, v in values.items():
            bus.write(name, j.id, v)
            got = bus.read(name, j.id)
            if got != v:
                bad.append(f"{j.name} (id {j.id}) {name} reads {got}, wrote {v}")
    return bad


def _config_lines(cfg: Any, baud: int, dt: float = 0.1) -> dict[str, str]:
    from reachboom_gym.backends.dynamixel.budget import max_rate_hz

    rate = min(SUGGESTED_RATE_HZ, max_rate_hz(baud, 3, cfg.return_delay_us, dt))
    return {"baudrate": str(baud), "rate_hz": f"{rate:g}"}


def write_config_copy(src: Path, dst: Path, values: dict[str, str]) -> None:
    """Copy the TOML ``src`` to ``dst`` with ``key = value`` lines replaced (comments kept)."""
    text = src.read_text()
    for key, value in values.items():
        text, n = re.subn(
            rf"(?m)^(\s*{key}\s*=\s*)[^#\n]*?(\s*(#.*)?)$", rf"\g<1>{value}\g<2>", text, count=1
        )
        if n != 1:
            raise ValueError(f"{src}: no '{key} = ...' line to replace")
    dst.parent.mkdir(parents=True, exist_ok=True)
    dst.write_text(text)


def _configure(bus: Any, cfg: Any, args: argparse.Namespace) -> int:
    from reachboom_gym.backends.dynamixel.scan import describe, scan_baud_rates

    found = {i: b for b, ids in scan_baud_rates(bus, cfg.ids).items() for i in ids}
    missing = [f"{j.name} (id {j.id})" for j in cfg.joints if j.id not in found]
    if missing:
        print(
            f"not on the bus at any baud rate: {missing}; found {found or 'nothing'}. Give each motor its "
            "id first (set-id, one motor connected at a time)"
        )
        return 1
    print("found " + ", ".join(f"id {i} at {b} baud" for i, b in sorted(found.items())))
    answering = _switch_baud(bus, cfg, found, args.baud)
    if answering != sorted(cfg.ids):
        print(f"after switching to {args.baud} baud only ids {answering} answer; run scan")
        return 1
    print(f"switched to {args.baud} baud with torque off: ids {answering} answer there")
    bad = _write_and_verify(bus, cfg)
    _print_motors([describe(bus, i) for i in cfg.ids])
    for b in bad:
        print(f"problem: {b}")
    _latency(args, args.ms if hasattr(args, "ms") else 1)
    lines = _config_lines(cfg, args.baud)
    print("the config needs:  [bus] baudrate = {baudrate}   [loop] rate_hz = {rate_hz}".format(**lines))
    if args.write_config is not None:
        write_config_copy(Path(args.config), args.write_config, {"port": f'"{args.port}"', **lines})
        print(f"wrote {args.write_config}")
    return 1 if bad else 0


def _latency(args: argparse.Namespace, ms: int) -> int:
    from reachboom_gym.backends.dynamixel.latency import SYSFS_USB_SERIAL, set_latency_timer

    res = set_latency_timer(args.port, ms, args.sysfs_root or SYSFS_USB_SERIAL)
    print(res.message)
    return 1 if res.status == "refused" else 0


def main(argv: list[str] | None = None) -> int:
    try:
        from reachboom_gym.backends.dynamixel.backend import HardwareError
        from reachboom_gym.backends.dynamixel.bus import BusError, MotorBus
        from reachboom_gym.backends.dynamixel.config import DynamixelConfig
    except ModuleNotFoundError as e:
        from reachboom_gym.cli import missing_extra

        return missing_extra(PROG, e)
    from reachboom_gym.cli import error_line

    args = _parser().parse_args(argv)
    try:
        cfg = DynamixelConfig.from_toml(args.config)
    except ValueError as e:
        return error_line(PROG, e)
    if args.command == "latency":
        return _latency(args, args.ms)
    bus = MotorBus(args.port, cfg.baudrate, cfg.ids, latency_ms=min(cfg.latency_timer_ms, 16.0))
    try:
        bus.open()
    except BusError as e:
        hint = "pass the adapter's device with --port (ls /dev/ttyUSB* /dev/serial/by-id/*)"
        return error_line(PROG, f"{e}; {hint}")
    try:
        if args.command == "scan":
            return _scan(bus, cfg)
        if args.command == "set-id":
            return _set_id(bus, args.old, args.new, args.baud)
        return _configure(bus, cfg, args)
    except (BusError, HardwareError, ValueError) as e:
        return error_line(PROG, e)
    finally:
        bus.close()


if __name__ == "__main__":
    sys.exit(main())
