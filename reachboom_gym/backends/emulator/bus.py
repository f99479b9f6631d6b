"""The emulated bus: three XL430s driving the boom model, answering Protocol 2.0 packets.

:class:`EmulatedBus` is transport-free: :meth:`handle` takes a parsed packet and returns the replies
with the time each leaves the bus; :meth:`advance` steps the physics. The pty server
(:mod:`reachboom_gym.backends.emulator.server`) moves the bytes.

Physics: the motors' shaft angles give the joint state through the config's calibrations; the boom
model (``reachboom_gym.model``) gives the gravity generalized force G(q) and the mass matrix, and each
motor delivers tau = (G_i + M_ii qdd_i + b_i qd_i) dq_i/dphi_i, phi the shaft angle; the gravity part
limits its speed on the torque-speed line and is shown in Present Load.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from reachboom_gym.backends.dynamixel.calibration import JointCalibration
from reachboom_gym.backends.dynamixel.config import DynamixelConfig
from reachboom_gym.backends.dynamixel.control_table import BAUD_RATES
from reachboom_gym.backends.dynamixel.units import RAD_PER_TICK
from reachboom_gym.backends.emulator import protocol as p
from reachboom_gym.backends.emulator.device import Device, MotorPhysics
from reachboom_gym.backends.emulator.faults import REPLY_FAULTS, Fault
from reachboom_gym.model import BoomParams, gravity_torque, mass_diagonal

#: Three XL430s as they leave the factory: all ID 1 at 57600 baud (position mode, Return Delay 250 us...).
FACTORY_MOTORS: list[dict[str, int]] = [{"ID": 1, "Baud_Rate": 1} for _ in range(3)]

#: Viscous friction at the joints (N*m*s/rad, N*m*s/rad, N*s/m): a small, plausible value.
JOINT_DAMPING = (0.02, 0.02, 0.5)


@dataclass
class BusStats:
    """Counters of what crossed the bus."""

    packets: int = 0
    bad_crc: int = 0
    replies: int = 0
    dropped: int = 0
    corrupted: int = 0
    delayed: int = 0
    by_instruction: dict[int, int] = field(default_factory=dict)
    bytes_in: int = 0
    bytes_out: int = 0
    max_packet_gap_s: float = 0.0
    watchdog_trips: int = 0
    #: packets no connected motor heard (sent at a baud rate none of them listens at)
    unheard: int = 0
    #: replies garbled because several motors share the ID they answer for
    collisions: int = 0


class EmulatedBus:
    """Motors on one bus, coupled through the boom model.

    Args:
        config: the hardware config (IDs and calibrations define the plant's joint map).
        params: boom parameters of the plant (gravity, masses).
        model_timing: add serial transfer time at ``config.baudrate`` (10 bits per byte) to replies.
        physics: motor constants.
        plant_calibrations: the plant's true ticks -> joint maps (default: the config's), e.g. a
            hysteresis curve while the host assumes a linear one.
        motors: per motor (joint order), register values to start from instead of the config's
            (e.g. ``{"ID": 1, "Baud_Rate": 1}``: a motor fresh from the factory). By default each
            motor has the config's ID and its baud rate.

    The motors listen at their own Baud Rate(8): :meth:`handle` is told the host's baud rate (the
    pty's termios speed) and a motor at another one hears nothing. Motors sharing an ID all act on a
    packet to it and their replies collide (the host sees corrupt packets), as on a real bus.
    """

    def __init__(
        self,
        config: DynamixelConfig,
        params: BoomParams | None = None,
        model_timing: bool = False,
        physics: MotorPhysics | None = None,
        plant_calibrations: list[JointCalibration] | None = None,
        motors: list[dict[str, int]] | None = None,
    ) -> None:
        self.config = config
        self.params = params or BoomParams()
        self.model_timing = model_timing
        self.baudrate = config.baudrate
        self.motors = [Device(j.id, physics or MotorPhysics()) for j in config.joints]
        baud_code = {v: k for k, v in BAUD_RATES.items()}[config.baudrate]
        if motors is not None and len(motors) != len(self.motors):
            raise ValueError(f"motors must give {len(self.motors)} register dicts, got {len(motors)}")
        for k, dev in enumerate(self.motors):
            dev.set("Baud_Rate", baud_code)
            for name, value in (motors[k] if motors is not None else {}).items():
                dev.set(name, value)
            dev.id = dev.get("ID")
        self._listeners: list[Device] = list(self.motors)
        self._collided: set[int] = set()
        self.cals = plant_calibrations or config.fresh_calibrations()
        self.faults: list[Fault] = []
        self.events: list[tuple[float, Fault]] = []
        self.stats = BusStats()
        self.last_packet = -math.inf
        #: when the transport last saw bytes waiting (a packet not yet handled); the watchdog counts it
        self.heard_at = -math.inf
        self._bus_free = -math.inf
        self._qd_prev = np.zeros(3)
        self.vanish_at: float | None = None
        self._baud = self.baudrate
        self.on_event: Callable[[str], None] | None = None

    @property
    def devices(self) -> dict[int, Device]:
        """The motors by their present ID (of motors sharing an ID, the first in joint order)."""
        out: dict[int, Device] = {}
        for dev in self.motors:
            out.setdefault(dev.id, dev)
        return out

    def connect(self, joints: list[int]) -> None:
        """Plug only the motors of these joint indices (0..2) into the bus; the others hear nothing."""
        for k, dev in enumerate(self.motors):
            dev.connected = k in joints

    # ---- plant ---------------------------------------------------------------------------
    def joint_state(self) -> np.ndarray:
        """True joint state x (6,) of the plant: rad, rad, m, rad/s, rad/s, m/s."""
        q, qd = np.zeros(3), np.zeros(3)
        for i, dev in enumerate(self.motors):
            q[i] = self.cals[i].measure(dev.shaft_ticks)
            qd[i] = self.cals[i].slope(dev.shaft_ticks, dev.velocity) * dev.velocity
        return np.concatenate((q, qd))

    def set_joint_state(self, q: np.ndarray) -> None:
        """Place the shafts at joint positions q (3,) (motors at rest, counters = shaft)."""
        q = np.asarray(q, dtype=float).reshape(3)
        for i, dev in enumerate(self.motors):
            dev.shaft_ticks = float(self.cals[i].to_ticks(q[i]))
            self.cals[i].reset_state(q[i])
            dev.velocity = dev.trajectory = 0.0
            dev.counter_base = 0.0
        self._qd_prev = np.zeros(3)

    def advance(self, dt: float, now: float) -> None:
        """Step the motors and the boom by ``dt`` s; fire due events; run the watchdogs."""
        for t, f in list(self.events):
            if now >= t:
                self.events.remove((t, f))
                self._fire(f, now)
        x = self.joint_state()
        q, qd = x[:3], x[3:]
        qdd = (qd - self._qd_prev) / dt if dt > 0 else np.zeros(3)
        self._qd_prev = qd
        g = gravity_torque(q, self.params)
        m = mass_diagonal(q, self.params, "lagrangian")
        tau_joint = m * qdd + np.asarray(JOINT_DAMPING) * qd
        for i, dev in enumerate(self.motors):
            gain = self.cals[i].slope(dev.shaft_ticks, dev.velocity) / RAD_PER_TICK  # joint units / shaft rad
            dev.load_torque = float((g[i] + tau_joint[i]) * gain)
            if dev.watchdog(now, max(dev.last_heard, self.heard_at)):
                self.stats.watchdog_trips += 1
            dev.step(dt, float(g[i] * gain))

    def inject(self, fault: Fault, now: float) -> None:
        """Arm a fault (reply faults apply to the next replies; events fire after ``after_s``)."""
        if fault.kind in REPLY_FAULTS:
            self.faults.append(fault)
        else:
            self.events.append((now + fault.after_s, fault))

    def _fire(self, f: Fault, now: float) -> None:
        hit = [d for d in self.motors if f.ids is None or d.id in f.ids]
        if f.kind == "overload":
            for d in hit:
                d.shutdown(5)
        elif f.kind == "reboot":
            for d in hit:
                d.reboot()
        elif f.kind == "vanish":
            self.vanish_at = now
        if self.on_event is not None:
            self.on_event(f.kind)

    # ---- protocol ------------------------------------------------------------------------
    def _byte_time(self, n: int) -> float:
        return n * 10.0 / self._baud if self.model_timing else 0.0

    def _find(self, dxl_id: int) -> Device | None:
        """The listening motor with this ID (several: the first; their replies will collide)."""
        found = [d for d in self._listeners if d.id == dxl_id]
        if len(found) > 1:
            self._collided.add(dxl_id)
        return found[0] if found else None

    def _find_all(self, dxl_id: int) -> list[Device]:
        return [d for d in self._listeners if d.id == dxl_id]

    def _reply_faults(self, dxl_id: int) -> list[Fault]:
        hit = []
        for f in list(self.faults):
            if not f.matches(dxl_id):
                continue
            if f.skip > 0:
                f.skip -= 1
                continue
            hit.append(f)
            if f.count > 0:
                f.count -= 1
                if f.count == 0:
                    self.faults.remove(f)
        return hit

    def _emit(self, out: list[tuple[float, bytes]], t: float, ids: list[int], pkt: bytes) -> float:
        """Queue ``pkt`` at time ``t`` (after faults); return when the bus is free again.

        A delayed reply delays the replies chained after it (sync/bulk read); a dropped one does not.
        """
        t_end = t + self._byte_time(len(pkt))
        delay = 0.0
        if any(i in self._collided for i in ids):  # two motors talk at once: the bytes are garbled
            self.stats.collisions += 1
            pkt = pkt[:7] + bytes(b & 0x5A for b in pkt[7:])
        for i in ids:
            for f in self._reply_faults(i):
                if f.kind == "drop":
                    self.stats.dropped += 1
                    return t_end
                if f.kind == "corrupt_crc":
                    self.stats.corrupted += 1
                    pkt = pkt[:-2] + bytes([pkt[-2] ^ 0xFF, pkt[-1]])
                if f.kind == "delay":
                    self.stats.delayed += 1
                    delay = max(delay, f.delay_s)
        out.append((t_end + delay, pkt))
        self._bus_free = max(self._bus_free, t_end + delay)
        self.stats.replies += 1
        self.stats.bytes_out += len(pkt)
        return t_end + delay  # on the half-duplex bus the next motor answers after this one

    def _rdt(self, dev: Device) -> float:
        return dev.get("Return_Delay_Time") * 2e-6

    def handle(self, pkt: p.Packet, now: float, host_baud: int | None = None) -> list[tuple[float, bytes]]:
        """Serve one instruction packet; return [(send time, bytes)] of the replies.

        ``host_baud``: the bit rate the host sent it at (None: every motor's own); only connected
        motors listening at that rate hear it (and count it for their Bus Watchdog).
        """
        self.stats.packets += 1
        self.stats.bytes_in += len(pkt.raw)
        out: list[tuple[float, bytes]] = []
        self._baud = host_baud or self.baudrate
        self._listeners = [
            d for d in self.motors if d.connected and (host_baud is None or d.baudrate == host_baud)
        ]
        self._collided = set()
        if not self._listeners:
            self.stats.unheard += 1
            return out
        # half duplex: a packet occupies the wire for its transfer time after whatever came before
        t = max(now, self._bus_free) + self._byte_time(len(pkt.raw))
        self._bus_free = t
        dev = self._find(pkt.id)
        if not pkt.crc_ok:
            self.stats.bad_crc += 1
            if dev is not None:
                self._emit(
                    out, t + self._rdt(dev), [dev.id], p.build_status(dev.id, dev.error_byte(p.ERR_CRC))
                )
            return out
        for d in self._listeners:  # a valid instruction packet: the motors' Bus Watchdogs restart
            d.last_heard = now
        if math.isfinite(self.last_packet) and self.stats.packets > 1:
            self.stats.max_packet_gap_s = max(self.stats.max_packet_gap_s, now - self.last_packet)
        self.last_packet = now
        inst = pkt.instruction
        self.stats.by_instruction[inst] = self.stats.by_instruction.get(inst, 0) + 1
        handler = _HANDLERS.get(inst)
        if handler is None:
            if dev is not None:
                self._emit(
                    out,
                    t + self._rdt(dev),
                    [dev.id],
                    p.build_status(dev.id, dev.error_byte(p.ERR_INSTRUCTION)),
                )
            return out
        handler(self, pkt, dev, now, t, out)
        return out

    def _status(
        self,
        out: list,
        t: float,
        dev: Device,
        err: int,
        params: bytes = b"",
        read: bool = False,
        dxl_id: int | None = None,
    ) -> float:
        level = dev.get("Status_Return_Level")
        if level == 0 or (level == 1 and not read):
            return t
        i = dev.id if dxl_id is None else dxl_id
        return self._emit(out, t + self._rdt(dev), [i], p.build_status(i, dev.error_byte(err), params))

    def _ping(self, pkt: p.Packet, dev: Device | None, now: float, t: float, out: list) -> None:
        if pkt.id == p.BROADCAST_ID:
            targets = sorted(self._listeners, key=lambda d: d.id)
            ids = [d.id for d in self._listeners]
            self._collided |= {i for i in ids if ids.count(i) > 1}
        else:
            targets = [dev] if dev is not None else []
        for d in targets:
            params = d.get("Model_Number").to_bytes(2, "little") + bytes([d.get("Firmware_Version")])
            t = self._emit(out, t + self._rdt(d), [d.id], p.build_status(d.id, d.error_byte(), params))

    def _read(self, pkt: p.Packet, dev: Device | None, now: float, t: float, out: list) -> None:
        if dev is None or len(pkt.params) != 4:
            if dev is not None:
                self._status(out, t, dev, p.ERR_DATA_LENGTH, read=True)
            return
        addr, length = _u16(pkt.params, 0), _u16(pkt.params, 2)
        err, data = dev.read(addr, length, now)
        self._status(out, t, dev, err, data, read=True)

    def _write(self, pkt: p.Packet, dev: Device | None, now: float, t: float, out: list) -> None:
        if len(pkt.params) < 3:
            if dev is not None:
                self._status(out, t, dev, p.ERR_DATA_LENGTH)
            return
        addr, data = _u16(pkt.params, 0), pkt.params[2:]
        if pkt.id == p.BROADCAST_ID:
            for d in self._listeners:
                d.write(addr, data)
        elif dev is not None:
            old_id = dev.id  # an ID write answers from the old ID, then takes effect
            for other in self._find_all(pkt.id)[1:]:
                other.write(addr, data)
            self._status(out, t, dev, dev.write(addr, data), dxl_id=old_id)

    def _sync_read(self, pkt: p.Packet, dev: Device | None, now: float, t: float, out: list) -> None:
        if pkt.id != p.BROADCAST_ID or len(pkt.params) < 5:
            return
        addr, length = _u16(pkt.params, 0), _u16(pkt.params, 2)
        for i in pkt.params[4:]:
            d = self._find(i)
            if d is None:
                continue
            err, data = d.read(addr, length, now)
            t = self._emit(out, t + self._rdt(d), [d.id], p.build_status(d.id, d.error_byte(err), data))

    def _fast_sync_read(self, pkt: p.Packet, dev: Device | None, now: float, t: float, out: list) -> None:
        """One status packet from ID 0xFE: [ERR ID DATA CRC] per motor, the last CRC = packet CRC."""
        if pkt.id != p.BROADCAST_ID or len(pkt.params) < 5:
            return
        addr, length = _u16(pkt.params, 0), _u16(pkt.params, 2)
        ids = [i for i in pkt.params[4:] if self._find(i) is not None]
        if not ids:
            return
        n = len(ids)
        size = 1 + n * (length + 4)
        body = bytearray(p.HEADER + bytes([p.BROADCAST_ID, size & 0xFF, size >> 8, p.STATUS]))
        for k, i in enumerate(ids):
            d = self._find(i)
            assert d is not None
            err, data = d.read(addr, length, now)
            body += bytes([d.error_byte(err), i]) + data
            crc = p.crc16(body)
            if k < n - 1:
                body += bytes([crc & 0xFF, crc >> 8])
        crc = p.crc16(body)
        pkt_bytes = bytes(body) + bytes([crc & 0xFF, crc >> 8])
        rdt = max(self._rdt(d) for d in self._listeners if d.id in ids)
        self._emit(out, t + rdt, ids, pkt_bytes)

    def _sync_write(self, pkt: p.Packet, dev: Device | None, now: float, t: float, out: list) -> None:
        if pkt.id != p.BROADCAST_ID or len(pkt.params) < 4:
            return
        addr, length = _u16(pkt.params, 0), _u16(pkt.params, 2)
        blocks = pkt.params[4:]
        for k in range(0, len(blocks) - length, length + 1):
            for d in self._find_all(blocks[k]):
                d.write(addr, blocks[k + 1 : k + 1 + length])

    def _bulk_read(self, pkt: p.Packet, dev: Device | None, now: float, t: float, out: list) -> None:
        if pkt.id != p.BROADCAST_ID:
            return
        prm = pkt.params
        for k in range(0, len(prm) - 4, 5):
            d = self._find(prm[k])
            if d is None:
                continue
            err, data = d.read(_u16(prm, k + 1), _u16(prm, k + 3), now)
            t = self._emit(out, t + self._rdt(d), [d.id], p.build_status(d.id, d.error_byte(err), data))

    def _bulk_write(self, pkt: p.Packet, dev: Device | None, now: float, t: float, out: list) -> None:
        prm, k = pkt.params, 0
        while k + 5 <= len(prm):
            length = _u16(prm, k + 3)
            for d in self._find_all(prm[k]):
                d.write(_u16(prm, k + 1), prm[k + 5 : k + 5 + length])
            k += 5 + length

    def _reboot(self, pkt: p.Packet, dev: Device | None, now: float, t: float, out: list) -> None:
        if dev is not None:
            self._status(out, t, dev, 0)
            for d in self._find_all(pkt.id):
                d.reboot()

    def _clear(self, pkt: p.Packet, dev: Device | None, now: float, t: float, out: list) -> None:
        if dev is None:
            return
        if pkt.params != bytes([0x01, 0x44, 0x58, 0x4C, 0x22]):
            self._status(out, t, dev, p.ERR_DATA_RANGE)
            return
        if abs(dev.velocity) > 1.0:
            self._status(out, t, dev, p.ERR_RESULT_FAIL)
            return
        dev.clear_multi_turn()
        self._status(out, t, dev, 0)


def _u16(b: bytes, i: int) -> int:
    return b[i] | b[i + 1] << 8


_HANDLERS: dict[int, Callable[..., None]] = {
    p.PING: EmulatedBus._ping,
    p.READ: EmulatedBus._read,
    p.WRITE: EmulatedBus._write,
    p.SYNC_READ: EmulatedBus._sync_read,
    p.FAST_SYNC_READ: EmulatedBus._fast_sync_read,
    p.SYNC_WRITE: EmulatedBus._sync_write,
    p.BULK_READ: EmulatedBus._bulk_read,
    p.BULK_WRITE: EmulatedBus._bulk_write,
    p.REBOOT: EmulatedBus._reboot,
    p.CLEAR: EmulatedBus._clear,
}
