"""The USB-serial adapter's latency timer (FTDI/U2D2: ``/sys/bus/usb-serial/devices/<tty>/latency_timer``).

The adapter holds received bytes until its buffer fills or this timer (ms) expires, so every reply can
wait up to its value: 16 ms by default, which alone exceeds a 50 Hz loop's budget. 1 ms is what fast
loops need. Writing the file needs root (or a udev rule, see ``docs/hardware.md``); a pty or a CDC-ACM
adapter has no such timer.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

SYSFS_USB_SERIAL = Path("/sys/bus/usb-serial/devices")


@dataclass(frozen=True)
class LatencyTimer:
    """What was found or done.

    Attributes:
        status: ``absent`` (not a USB-serial adapter), ``ok`` (already at most the wanted value),
            ``set`` (written and read back), ``refused`` (the OS did not allow the write).
        path: the sysfs file (None when absent).
        before_ms, after_ms: the value before and after (None when absent).
        message: one line for the user (for ``refused``: the command that sets it).
    """

    status: str
    path: Path | None
    before_ms: int | None
    after_ms: int | None
    message: str


def latency_timer_path(port: str, root: Path = SYSFS_USB_SERIAL) -> Path:
    """The sysfs file of ``port``'s adapter (symlinks such as /dev/serial/by-id/... resolved)."""
    return Path(root) / os.path.basename(os.path.realpath(port)) / "latency_timer"


def read_latency_timer(port: str, root: Path = SYSFS_USB_SERIAL) -> int | None:
    """The adapter's latency timer, ms (None: no such file)."""
    path = latency_timer_path(port, root)
    try:
        return int(path.read_text().strip())
    except (OSError, ValueError):
        return None


def set_latency_timer(port: str, ms: int = 1, root: Path = SYSFS_USB_SERIAL) -> LatencyTimer:
    """Set ``port``'s latency timer to ``ms`` (1..255) where the OS allows; else name the line that does."""
    if not 1 <= int(ms) <= 255:
        raise ValueError(f"latency timer must be 1..255 ms, got {ms!r}")
    path = latency_timer_path(port, root)
    before = read_latency_timer(port, root)
    if before is None:
        return LatencyTimer(
            "absent",
            None,
            None,
            None,
            f"{port} has no latency timer (not a USB-serial adapter): nothing to set",
        )
    if before <= ms:
        return LatencyTimer("ok", path, before, before, f"USB latency timer of {port}: {before} ms")
    try:
        path.write_text(f"{int(ms)}\n")
        after = read_latency_timer(port, root)
    except OSError as e:
        return LatencyTimer(
            "refused",
            path,
            before,
            before,
            f"USB latency timer of {port} is {before} ms and cannot be set here ({e.strerror or e}); "
            f"run: echo {int(ms)} | sudo tee {path}",
        )
    if after != ms:
        return LatencyTimer(
            "refused",
            path,
            before,
            after,
            f"wrote {ms} to {path} but it reads {after}; run: echo {ms} | sudo tee {path}",
        )
    return LatencyTimer("set", path, before, after, f"USB latency timer of {port}: {before} ms -> {after} ms")


def latency_timer_advice(port: str, root: Path = SYSFS_USB_SERIAL) -> str | None:
    """A one-line warning when ``port``'s adapter waits more than 1 ms per reply (None: fine or absent)."""
    value = read_latency_timer(port, root)
    if value is None or value <= 1:
        return None
    path = latency_timer_path(port, root)
    return (
        f"the USB adapter's latency timer is {value} ms: each reply may wait that long (a 50 Hz loop needs "
        f"1 ms); run: echo 1 | sudo tee {path}   (or python scripts/setup_motors.py --port {port} latency)"
    )


__all__ = [
    "LatencyTimer",
    "latency_timer_advice",
    "latency_timer_path",
    "read_latency_timer",
    "set_latency_timer",
]
