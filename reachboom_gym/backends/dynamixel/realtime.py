"""The loop's timing aids: SCHED_FIFO priority while the backend is open, and the deadline wait."""

from __future__ import annotations

import os
import time

from reachboom_gym.backends.dynamixel.faults import HardwareError

#: the deadline wait sleeps until this close to the deadline, then spins (sleep overshoots ~0.1 ms)
SPIN_MARGIN_S = 5e-4


def enter_realtime(priority: int) -> tuple[int, int] | None:
    """Run this process at SCHED_FIFO ``priority`` (0: leave it alone); the scheduling to restore.

    Raises:
        HardwareError: the process may not (needs root or CAP_SYS_NICE).
    """
    if priority == 0:
        return None
    saved = (os.sched_getscheduler(0), os.sched_getparam(0).sched_priority)
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except PermissionError:
        raise HardwareError(
            f"realtime_priority {priority} needs root or CAP_SYS_NICE; set it to 0 to run without"
        ) from None
    return saved


def leave_realtime(saved: tuple[int, int] | None) -> None:
    """Restore the scheduling :func:`enter_realtime` returned; never raises."""
    if saved is not None:
        try:
            os.sched_setscheduler(0, saved[0], os.sched_param(saved[1]))
        except OSError:
            pass


def wait_until(t: float) -> float:
    """Sleep, then spin the last ``SPIN_MARGIN_S``, until ``time.perf_counter() >= t``; return the time."""
    while True:
        now = time.perf_counter()
        left = t - now
        if left <= 0:
            return now
        if left > SPIN_MARGIN_S:
            time.sleep(left - SPIN_MARGIN_S)
