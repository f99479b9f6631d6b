"""Run the emulator in its own process and talk to it (inspect registers, inject faults).

A separate process keeps the emulator's timing independent of the host's Python (the SDK polls the
port in a busy loop, which would starve an emulator thread of the GIL).
"""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import threading
from multiprocessing.connection import Connection
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from reachboom_gym.backends.dynamixel.config import DynamixelConfig
from reachboom_gym.backends.emulator.faults import Fault
from reachboom_gym.model import BoomParams


class EmulatorProcess:
    """A Protocol 2.0 emulator of the boom's three XL430s on a pseudo-terminal, in a child process.

    Args:
        config: hardware config (motor IDs, calibrations, baud rate); default the prototype's.
        params: boom parameters of the emulated plant (default Earth gravity).
        q0: initial joint positions (3,) [rad, rad, m] (default [0, 0, 0.15]).
        model_timing: add serial transfer time at the configured baud rate to every reply.
        plant_boom: the plant's true boom map, when it should differ from the config's: ``"lookup"``
            (the measured extending curve) or ``"hysteresis"`` (extending/retracting curves) -- a
            calibration gap between what the host assumes and what the boom does.
        motors: per motor (joint order), register values to start from instead of the config's ID
            and baud rate, e.g. :data:`~reachboom_gym.backends.emulator.bus.FACTORY_MOTORS` (three
            motors fresh from the factory: all ID 1 at 57600 baud).

    Use as a context manager; :attr:`port` is the device path to give the backend.
    """

    def __init__(
        self,
        config: DynamixelConfig | None = None,
        params: BoomParams | None = None,
        q0: ArrayLike | None = (0.0, 0.0, 0.15),
        model_timing: bool = False,
        plant_boom: str | None = None,
        motors: list[dict[str, int]] | None = None,
    ) -> None:
        self.config = config or DynamixelConfig.prototype()
        parent, child = socket.socketpair()
        q = None if q0 is None else list(np.asarray(q0, dtype=float).reshape(3))
        env = dict(os.environ)
        root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__)))))
        env["PYTHONPATH"] = os.pathsep.join(
            [root] + [p for p in env.get("PYTHONPATH", "").split(os.pathsep) if p]
        )
        self._proc = subprocess.Popen(
            [sys.executable, "-m", "reachboom_gym.backends.emulator.server", str(child.fileno())],
            pass_fds=(child.fileno(),),
            env=env,
        )
        child.close()
        self._conn = Connection(parent.detach())
        self._lock = threading.Lock()
        self._conn.send((self.config, params, model_timing, q, plant_boom, motors))
        if not self._conn.poll(30.0):
            self._proc.kill()
            raise RuntimeError("emulator did not start within 30 s")
        status, port = self._conn.recv()
        self.port: str = port

    def _call(self, *cmd: Any) -> Any:
        with self._lock:
            if self._proc.poll() is not None:
                raise RuntimeError("emulator process is not running")
            self._conn.send(cmd)
            if not self._conn.poll(10.0):
                raise RuntimeError(f"emulator did not answer {cmd[0]!r}")
            status, result = self._conn.recv()
        if status != "ok":
            raise RuntimeError(f"emulator command {cmd[0]!r} failed: {result}")
        return result

    def register(self, dxl_id: int, name: str) -> int:
        """Current value of a motor's control-table register (signed where signed)."""
        return int(self._call("get", dxl_id, name))

    def motor_register(self, joint: int, name: str) -> int:
        """A register of the motor of joint ``joint`` (0..2), whatever its ID."""
        return int(self._call("get_motor", joint, name))

    def connect(self, joints: list[int]) -> None:
        """Plug only the motors of these joints (0..2) into the bus (the others are unplugged)."""
        self._call("connect", list(joints))

    def set_joints(self, q: ArrayLike) -> None:
        """Place the plant at joint positions q (3,) [rad, rad, m], at rest."""
        self._call("set_joints", list(np.asarray(q, dtype=float).reshape(3)))

    def joint_state(self) -> np.ndarray:
        """The plant's true state x (6,)."""
        return np.asarray(self._call("joint_state"))

    def inject(self, fault: Fault) -> None:
        """Arm a fault (see :mod:`reachboom_gym.backends.emulator.faults`)."""
        self._call("fault", fault)

    def clear_faults(self) -> None:
        """Disarm every pending fault."""
        self._call("clear_faults")

    def stats(self) -> dict[str, Any]:
        """Bus counters and per-motor facts (torque, max |Goal Velocity| seen, rejected writes)."""
        return dict(self._call("stats"))

    def timing(self) -> dict[str, float]:
        """The emulator's own latency record: request-to-reply serve time and reply send lateness
        (p50/p99/max, s; see :class:`~reachboom_gym.backends.emulator.server.ServerTiming`)."""
        return dict(self._call("timing"))

    def reset_timing(self) -> None:
        """Forget the latency record (e.g. after setup traffic)."""
        self._call("reset_timing")

    def torque_enabled(self) -> list[int]:
        """Torque Enable of every motor, in joint order."""
        return [self.register(i, "Torque_Enable") for i in self.config.ids]

    def close(self) -> None:
        """Stop the emulator process. Idempotent."""
        if self._proc.poll() is None:
            try:
                self._call("stop")
            except (RuntimeError, OSError, EOFError):
                pass
            try:
                self._proc.wait(5.0)
            except subprocess.TimeoutExpired:
                self._proc.kill()
                self._proc.wait(5.0)
        self._conn.close()

    def __enter__(self) -> EmulatorProcess:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
