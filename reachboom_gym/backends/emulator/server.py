"""The emulator's event loop: a pseudo-terminal carrying Protocol 2.0 bytes, plus a control pipe.

The host opens the pty's slave path as if it were ``/dev/ttyUSB0`` (the real ``dynamixel_sdk``
``PortHandler`` does exactly that). The loop reads instruction packets from the master side, steps
the physics at 1 kHz of wall-clock time, sends replies when they are due (serial transfer time and
Return Delay Time included when modelled), and answers control commands (inspect registers, inject
faults) from the test or benchmark that started it.
"""

from __future__ import annotations

import dataclasses
import errno
import fcntl
import heapq
import os
import select
import struct
import termios
import time
import tty
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from reachboom_gym.backends.emulator.bus import EmulatedBus
from reachboom_gym.backends.emulator.protocol import PacketParser

PHYSICS_DT = 2e-3
#: termios speed constants -> bit/s (the XL430's rates that have one); others are read with TCGETS2
_TERMIOS_SPEEDS = {
    getattr(termios, f"B{b}"): b
    for b in (9600, 57600, 115200, 1_000_000, 2_000_000, 3_000_000, 4_000_000)
    if hasattr(termios, f"B{b}")
}
_BOTHER = 0o010000
_TCGETS2 = 0x802C542A  # Linux: struct termios2 (c_ispeed/c_ospeed hold the rate itself)


def host_baudrate(fd: int) -> int | None:
    """The bit rate the host set on the pty (its termios output speed), or None if unknown."""
    try:
        speed = termios.tcgetattr(fd)[5]
    except termios.error:
        return None
    if speed in _TERMIOS_SPEEDS:
        return _TERMIOS_SPEEDS[speed]
    if speed == _BOTHER:  # a custom rate (e.g. 4.5 Mbit/s), set through termios2
        try:
            buf = fcntl.ioctl(fd, _TCGETS2, bytes(44))
        except OSError:
            return None
        return int(struct.unpack("4I B 19B 2I", buf)[-1])
    return None


#: after a stall of the emulator process the physics catches up in at most this many steps
MAX_CATCH_UP_STEPS = 4
#: how many recent timing samples the server keeps
TIMING_SAMPLES = 20_000


@dataclass
class ServerTiming:
    """The emulator's own latency record (recent samples, s).

    Attributes:
        serve_s: from waking with a request to its replies being queued (physics step included).
        send_late_s: how late each reply left, against the time it was due (0 when transfer time is
            not modelled: due = when the request was handled).
        physics_steps: physics steps taken; catch_ups: wake-ups that had to catch up a stall.
    """

    serve_s: deque[float] = field(default_factory=lambda: deque(maxlen=TIMING_SAMPLES))
    send_late_s: deque[float] = field(default_factory=lambda: deque(maxlen=TIMING_SAMPLES))
    physics_steps: int = 0
    catch_ups: int = 0

    def summary(self) -> dict[str, float]:
        """Percentiles (p50, p99, max) of both records, s, and the counters."""
        out: dict[str, float] = {"physics_steps": self.physics_steps, "catch_ups": self.catch_ups}
        for name in ("serve_s", "send_late_s"):
            a = np.asarray(getattr(self, name), dtype=float)
            for q, label in ((50, "p50"), (99, "p99"), (100, "max")):
                out[f"{name[:-2]}_{label}_s"] = float(np.percentile(a, q)) if a.size else 0.0
            out[f"{name[:-2]}_n"] = float(a.size)
        return out


class PtyServer:
    """Serve an :class:`EmulatedBus` on a new pseudo-terminal.

    Args:
        bus: the emulated bus.
        control: a ``multiprocessing`` connection for control commands (or ``None``).
    """

    def __init__(self, bus: EmulatedBus, control: Any = None) -> None:
        self.bus = bus
        self.control = control
        self.master, self.slave = os.openpty()
        tty.setraw(self.slave)
        os.set_blocking(self.master, False)
        self.port = os.ttyname(self.slave)
        self.parser = PacketParser()
        self._out: list[tuple[float, int, bytes]] = []
        self._seq = 0
        self.running = True
        self.timing = ServerTiming()
        self._t_phys = time.monotonic()
        self.bus.last_packet = self._t_phys
        for dev in self.bus.motors:
            dev.last_heard = self._t_phys

    def _vanish(self) -> None:
        if self.master >= 0:
            os.close(self.master)
            self.master = -1
            self._out.clear()

    def poll(self, max_wait: float = 1e-3) -> None:
        """One iteration: wait for bytes/commands at most ``max_wait`` s, then serve and step.

        Order: read the request bytes, bring the physics up to now, answer, send what is due, then
        control commands. A packet that waited in the pty while this process was not scheduled (a
        stall no real motor has) counts as heard now, so it does not trip the Bus Watchdog.
        """
        fds = [self.master] if self.master >= 0 else []
        if self.control is not None:
            fds.append(self.control.fileno())
        now = time.monotonic()
        wait = max_wait if not self._out else max(0.0, min(max_wait, self._out[0][0] - now))
        if fds:
            ready, _, _ = select.select(fds, [], [], wait)
        else:
            time.sleep(wait)
            ready = []
        now = time.monotonic()
        packets = self._receive() if self.master >= 0 and self.master in ready else []
        self._step_physics(now, heard=bool(packets))
        baud = host_baudrate(self.master) if packets else None
        for pkt in packets:
            for t, b in self.bus.handle(pkt, now, baud):
                heapq.heappush(self._out, (t, self._seq, b))
                self._seq += 1
        if packets:
            self.timing.serve_s.append(time.monotonic() - now)
        self._send_due(time.monotonic())
        if self.control is not None and self.control.fileno() in ready:
            try:
                cmd = self.control.recv()
            except (EOFError, OSError):  # the process that started us is gone: stop
                self.running = False
                return
            self._command(cmd)
        if self.bus.vanish_at is not None:
            self._vanish()
        self._send_due(time.monotonic())

    def _step_physics(self, now: float, heard: bool = False) -> None:
        """Advance the motors to ``now`` in PHYSICS_DT steps; after a stall of this process, in at most
        MAX_CATCH_UP_STEPS longer steps (the motor model is stable for any step) so the catch-up does not
        delay the reply."""
        gap = now - self._t_phys
        if gap > 0.2:  # the host process stalled us; don't replay it all
            self._t_phys = now - 0.2
            gap = 0.2
        n = int(gap / PHYSICS_DT)
        if n <= 0:
            return
        self.timing.physics_steps += n
        if n > MAX_CATCH_UP_STEPS:
            self.timing.catch_ups += 1
        steps = min(n, MAX_CATCH_UP_STEPS)
        dt = n * PHYSICS_DT / steps
        if heard:
            self.bus.heard_at = now
        for _ in range(steps):
            self._t_phys += dt
            self.bus.advance(dt, self._t_phys)

    def _receive(self) -> list[Any]:
        try:
            data = os.read(self.master, 4096)
        except OSError as e:
            if e.errno in (errno.EAGAIN, errno.EWOULDBLOCK):
                return []
            raise
        return self.parser.feed(data)

    def _send_due(self, now: float) -> None:
        while self._out and self._out[0][0] <= now and self.master >= 0:
            due, _, b = heapq.heappop(self._out)
            try:
                os.write(self.master, b)
            except BlockingIOError:
                pass  # nobody reads the port: the bytes are lost, as on a real bus
            self.timing.send_late_s.append(time.monotonic() - due)

    def _command(self, cmd: tuple[Any, ...]) -> None:
        op, args = cmd[0], cmd[1:]
        try:
            result = self._dispatch(op, args)
            self.control.send(("ok", result))
        except Exception as e:  # noqa: BLE001 - the error goes back to the caller
            self.control.send(("error", f"{type(e).__name__}: {e}"))

    def _dispatch(self, op: str, args: tuple[Any, ...]) -> Any:
        bus, now = self.bus, time.monotonic()
        table: dict[str, Callable[[], Any]] = {
            "port": lambda: self.port,
            "get": lambda: bus.devices[args[0]].get(args[1]),
            "get_motor": lambda: bus.motors[args[0]].get(args[1]),
            "connect": lambda: bus.connect(list(args[0])),
            "set_joints": lambda: bus.set_joint_state(np.asarray(args[0])),
            "joint_state": lambda: bus.joint_state().tolist(),
            "fault": lambda: bus.inject(args[0], now),
            "clear_faults": lambda: self._clear_faults(),
            "stats": lambda: self._stats(),
            "timing": lambda: self.timing.summary(),
            "reset_timing": lambda: setattr(self, "timing", ServerTiming()),
            "stop": lambda: setattr(self, "running", False),
        }
        if op not in table:
            raise ValueError(f"unknown emulator command {op!r}; accepted: {sorted(table)}")
        if op == "get":
            bus.devices[args[0]].refresh(now)
        if op == "get_motor":
            bus.motors[args[0]].refresh(now)
        return table[op]()

    def _clear_faults(self) -> None:
        self.bus.faults.clear()
        self.bus.events.clear()

    def _stats(self) -> dict[str, Any]:
        s = dataclasses.asdict(self.bus.stats)
        s["devices"] = {
            d.id: {
                "torque_enable": d.get("Torque_Enable"),
                "max_abs_goal_velocity": d.max_abs_goal_velocity,
                "rejected_writes": d.rejected_writes,
                "hardware_error": d.hardware_error,
                "bus_watchdog": d.get("Bus_Watchdog"),
                "velocity_ticks_s": d.velocity,
            }
            for d in reversed(self.bus.motors)
        }
        s["port_open"] = self.master >= 0
        return s

    def serve_forever(self) -> None:
        """Run until a ``stop`` command (or forever without a control pipe)."""
        try:
            while self.running:
                self.poll()
        finally:
            self._vanish()
            os.close(self.slave)


def _raise_priority() -> None:
    """Run the emulated motors at real-time priority where allowed (they are hardware: they don't
    wait for the scheduler). The loop sleeps in ``select``, so this costs other processes little."""
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(10))
    except (OSError, AttributeError):
        try:
            os.nice(-10)
        except OSError:
            pass


def plant_calibrations(config: Any, plant_boom: str | None) -> Any:
    """The plant's true joint maps: the config's, or the boom's measured ``lookup``/``hysteresis`` curve."""
    if plant_boom is None:
        return None
    from reachboom_gym.backends.dynamixel.calibration import HysteresisBoomCalibration, LookupBoomCalibration

    cals = config.fresh_calibrations()
    if plant_boom == "hysteresis":
        cals[2] = HysteresisBoomCalibration.from_csv()
    elif plant_boom == "lookup":
        cals[2] = LookupBoomCalibration.from_csv("extending.csv")
    else:
        raise ValueError(f"plant_boom must be None, 'lookup' or 'hysteresis', got {plant_boom!r}")
    return cals


def run_server(
    config: Any,
    params: Any,
    model_timing: bool,
    x0: Any,
    conn: Any,
    plant_boom: str | None = None,
    motors: list[dict[str, int]] | None = None,
) -> None:
    """Process entry point: build the bus, place the boom at ``x0`` (q (3,)), serve on a pty."""
    _raise_priority()
    bus = EmulatedBus(
        config,
        params,
        model_timing=model_timing,
        plant_calibrations=plant_calibrations(config, plant_boom),
        motors=motors,
    )
    if x0 is not None:
        bus.set_joint_state(np.asarray(x0, dtype=float)[:3])
    server = PtyServer(bus, conn)
    conn.send(("ok", server.port))
    server.serve_forever()


def serve(
    config: Any,
    params: Any = None,
    model_timing: bool = False,
    q0: Any = (0.0, 0.0, 0.15),
    duration: float | None = None,
    on_ready: Callable[[str], None] | None = None,
    motors: list[dict[str, int]] | None = None,
) -> dict[str, Any]:
    """Serve the emulator in this process (Ctrl-C or ``duration`` s ends it); returns the bus stats.

    ``on_ready(port)`` is called once the pty exists (the scripts print the port there); ``motors``
    as in :class:`EmulatedBus` (e.g. :data:`FACTORY_MOTORS`).
    """
    _raise_priority()
    bus = EmulatedBus(config, params, model_timing=model_timing, motors=motors)
    if q0 is not None:
        bus.set_joint_state(np.asarray(q0, dtype=float)[:3])
    server = PtyServer(bus)
    if on_ready is not None:
        on_ready(server.port)
    t_end = None if duration is None else time.monotonic() + duration
    try:
        while server.running and (t_end is None or time.monotonic() < t_end):
            server.poll()
    except KeyboardInterrupt:
        pass
    finally:
        stats = server._stats()
        server._vanish()
        os.close(server.slave)
    return stats


def _child_main(argv: list[str] | None = None) -> None:
    """``python -m reachboom_gym.backends.emulator.server FD``: serve with the control pipe on FD."""
    import sys
    from multiprocessing.connection import Connection

    args = sys.argv[1:] if argv is None else argv
    conn = Connection(int(args[0]))
    config, params, model_timing, x0, plant_boom, motors = conn.recv()
    run_server(config, params, model_timing, x0, conn, plant_boom, motors)


if __name__ == "__main__":
    _child_main()
