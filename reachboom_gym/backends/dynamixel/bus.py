"""Register access by name for a set of motors, over the real ``dynamixel_sdk`` (Protocol 2.0).

One :class:`MotorBus` owns the port. ``read``/``write`` address one motor; ``sync_write`` sends one
``GroupSyncWrite`` packet to all motors; ``sync_read`` sends one ``GroupSyncRead`` of a contiguous
block of registers and keeps each reply's error byte (the SDK's group reader drops it), so a
hardware-error Alert is seen on the very cycle it appears. Signed values are converted here and
nowhere else. Failures raise :class:`BusError`.
"""

from __future__ import annotations

import select
import termios
import time
from dataclasses import dataclass
from typing import Any

import dynamixel_sdk as sdk
import serial
from dynamixel_sdk import protocol2_packet_handler as dxl_p2

from reachboom_gym.backends.dynamixel.control_table import (
    SIGNED_REGISTERS,
    register,
    to_signed,
    to_unsigned,
)

ALERT_BIT = 0x80


class BusError(RuntimeError):
    """A failed bus transaction.

    Attributes:
        kind: ``timeout``, ``corrupt``, ``packet`` (the motor answered with an error), ``port``
            (the serial device failed or vanished) or ``comm`` (other SDK failures).
        ids: the motors involved.
    """

    def __init__(self, message: str, kind: str, ids: tuple[int, ...] = ()) -> None:
        super().__init__(message)
        self.kind = kind
        self.ids = ids


class _PortHandler(sdk.PortHandler):
    """``PortHandler`` with a configurable USB latency term in its reply timeout.

    The SDK waits ``bytes * 10 / baud + 2 * LATENCY_TIMER + 2`` ms for a reply with LATENCY_TIMER
    fixed at 16 ms (the FTDI default); adapters set to 1 ms, and the emulator, allow a shorter wait.
    """

    def __init__(self, port_name: str, latency_ms: float) -> None:
        super().__init__(port_name)
        self.latency_ms = float(latency_ms)

    def readPort(self, length: int) -> bytes:  # noqa: N802 - SDK API
        """Read up to ``length`` bytes; if none are waiting, block up to 0.5 ms for some.

        The SDK polls this in a loop until its timeout; waiting in ``select`` instead of spinning
        leaves the CPU to the rest of the machine and wakes as soon as bytes arrive.
        """
        data = self.ser.read(length)
        if not data:
            select.select([self.ser.fileno()], [], [], 0.0005)
            data = self.ser.read(length)
        return data

    def setPacketTimeout(self, packet_length: int) -> None:  # noqa: N802 - SDK API
        self.packet_start_time = self.getCurrentTime()
        self.packet_timeout = self.tx_time_per_byte * packet_length + 2.0 * self.latency_ms + 2.0


def _comm_kind(result: int) -> str:
    return {
        sdk.COMM_RX_TIMEOUT: "timeout",
        sdk.COMM_RX_CORRUPT: "corrupt",
        sdk.COMM_RX_FAIL: "timeout",
    }.get(result, "comm")


@dataclass
class SyncReadResult:
    """One sync read: values per motor and register, and each reply's error byte."""

    values: dict[int, dict[str, int]]
    errors: dict[int, int]
    latency_s: float


class MotorBus:
    """Protocol 2.0 bus of motors on one serial port.

    Args:
        port: serial device path.
        baudrate: bit/s.
        ids: motor IDs on the bus.
        latency_ms: USB latency term of the reply timeout (see :class:`_PortHandler`).
    """

    def __init__(self, port: str, baudrate: int, ids: tuple[int, ...], latency_ms: float = 16.0) -> None:
        self.ids = tuple(ids)
        self.baudrate = int(baudrate)
        self.port = _PortHandler(port, latency_ms)
        self.packet = sdk.PacketHandler(2.0)
        self._writers: dict[str, sdk.GroupSyncWrite] = {}
        self._readers: dict[tuple[int, int], sdk.GroupSyncRead] = {}
        self.is_open = False
        #: status packets dropped because their ID or length did not fit the request (late replies)
        self.stale_replies = 0

    # ---- port ----------------------------------------------------------------------------
    def open(self) -> None:
        """Open the port at the configured baud rate (``BusError(kind='port')`` on failure)."""
        try:
            ok = self.port.openPort() and self.port.setBaudRate(self.baudrate)
        except (serial.SerialException, OSError) as e:
            raise BusError(f"cannot open serial port {self.port.port_name!r}: {e}", "port") from None
        if not ok:
            raise BusError(f"cannot open serial port {self.port.port_name!r} at {self.baudrate} baud", "port")
        self.is_open = True

    def set_baudrate(self, baudrate: int) -> None:
        """Switch the open port to ``baudrate`` bit/s (``BusError(kind='port')`` if the SDK refuses it)."""
        ok = self._guard(self.port.setBaudRate, int(baudrate))
        if not ok:
            raise BusError(
                f"the dynamixel-sdk cannot open {self.port.port_name!r} at {baudrate} baud", "port"
            )
        self.baudrate = int(baudrate)

    def broadcast_ping(self) -> dict[int, tuple[int, int]]:
        """PING to every ID at once: {id: (model number, firmware version)} of the motors that answered.

        Waits the SDK's full broadcast window (~14 bytes x 252 IDs of wire time + 0.77 s). Replies
        that collide (two motors with one ID) are dropped as corrupt.
        """
        data, _ = self._guard(self.packet.broadcastPing, self.port)
        return {int(i): (int(v[0]), int(v[1])) for i, v in data.items()}

    def close(self) -> None:
        """Close the port (idempotent; never raises)."""
        if self.is_open:
            try:
                self.port.closePort()
            except Exception:  # noqa: BLE001 - the port may already be gone
                pass
            self.is_open = False

    def _guard(self, fn: Any, *args: Any) -> Any:
        """Call an SDK function, turning serial exceptions into ``BusError(kind='port')``.

        A status packet shorter than the request (a stale reply of an earlier, timed-out request that
        arrived late) makes the SDK index past its data: that is a ``corrupt`` reply.
        """
        try:
            return fn(*args)
        except (serial.SerialException, OSError, TypeError, termios.error) as e:
            self.port.is_using = False
            raise BusError(f"serial port {self.port.port_name!r} failed: {e}", "port") from None
        except IndexError:
            self.port.is_using = False
            raise BusError(f"short status packet from {fn.__name__} (a stale reply?)", "corrupt") from None
        except BaseException:
            # KeyboardInterrupt (or any exception) between the SDK's txPacket and rxPacket leaves its
            # "port in use" flag set, and every later packet would fail with COMM_PORT_BUSY: the
            # safe stop's torque-off among them.
            self.port.is_using = False
            raise

    def recover(self) -> None:
        """Forget a transaction cut short: clear the port's busy flag and drop stale input bytes."""
        self.port.is_using = False
        try:
            self.port.clearPort()
        except Exception:  # noqa: BLE001 - the port may be gone; the next write says so
            pass

    # ---- single motor ---------------------------------------------------------------------
    # Every single-motor transaction waits for a status packet of the right ID *and* length
    # (``_read_status``), not the SDK's ``txRxPacket``, which takes the first packet with the right ID:
    # a late reply to an earlier request of another length would pass for this one's.
    def _single(self, dxl_id: int, instruction: int, params: list[int], n_reply: int, what: str) -> list[int]:
        """Send one instruction to ``dxl_id``; return the data of its status packet (``n_reply`` bytes).

        Raises:
            ValueError: ``dxl_id`` is not a unicast ID (0..252).
            BusError: no such status packet before the SDK's packet timeout, or it reports an error.
        """
        if not 0 <= dxl_id < sdk.BROADCAST_ID:
            raise ValueError(f"motor id must be in [0, 252], got {dxl_id!r}")
        tx = [0] * (10 + len(params))
        tx[dxl_p2.PKT_ID] = dxl_id
        tx[dxl_p2.PKT_LENGTH_L] = (len(params) + 3) & 0xFF
        tx[dxl_p2.PKT_LENGTH_H] = (len(params) + 3) >> 8
        tx[dxl_p2.PKT_INSTRUCTION] = instruction
        tx[dxl_p2.PKT_PARAMETER0 : dxl_p2.PKT_PARAMETER0 + len(params)] = params
        result = self._guard(self.packet.txPacket, self.port, tx)
        if result != sdk.COMM_SUCCESS:
            self._check(result, 0, (dxl_id,), what)
        self.port.setPacketTimeout(11 + n_reply)
        data, result, err = self._guard(self._read_status, dxl_id, n_reply)
        self._check(result, err & ~ALERT_BIT, (dxl_id,), what)
        return data

    def ping(self, dxl_id: int) -> int:
        """Model number of motor ``dxl_id``."""
        data = self._single(dxl_id, sdk.INST_PING, [], 3, "ping")
        return data[0] | data[1] << 8

    def read(self, name: str, dxl_id: int) -> int:
        """Read one register of one motor (signed where signed)."""
        addr, size = register(name)
        data = self._single(dxl_id, sdk.INST_READ, [addr & 0xFF, addr >> 8, size, 0], size, f"read {name}")
        value = int.from_bytes(bytes(data), "little")
        return to_signed(value, size) if name in SIGNED_REGISTERS else value

    def write(self, name: str, dxl_id: int, value: int) -> None:
        """Write one register of one motor and check the status packet."""
        addr, size = register(name)
        raw = list(to_unsigned(value, size).to_bytes(size, "little"))
        self._single(dxl_id, sdk.INST_WRITE, [addr & 0xFF, addr >> 8, *raw], 0, f"write {name}={value}")

    def reboot(self, dxl_id: int) -> None:
        """REBOOT instruction (torque off, errors cleared, multi-turn position lost)."""
        self._single(dxl_id, sdk.INST_REBOOT, [], 0, "reboot")

    def _check(self, result: int, err: int, ids: tuple[int, ...], what: str) -> None:
        if result != sdk.COMM_SUCCESS:
            raise BusError(
                f"{what} on motor(s) {list(ids)}: {self.packet.getTxRxResult(result)}",
                _comm_kind(result),
                ids,
            )
        if err:
            raise BusError(
                f"{what} on motor(s) {list(ids)}: {self.packet.getRxPacketError(err)}", "packet", ids
            )

    # ---- groups --------------------------------------------------------------------------
    def sync_write(self, name: str, values: dict[int, int]) -> float:
        """One GroupSyncWrite of register ``name``; returns the time it took, s."""
        addr, size = register(name)
        group = self._writers.get(name)
        if group is None:
            group = self._writers[name] = sdk.GroupSyncWrite(self.port, self.packet, addr, size)
        group.clearParam()
        for dxl_id, v in values.items():
            group.addParam(dxl_id, list(to_unsigned(v, size).to_bytes(size, "little")))
        t0 = time.perf_counter()
        result = self._guard(group.txPacket)
        dt = time.perf_counter() - t0
        if result != sdk.COMM_SUCCESS:
            raise BusError(
                f"sync write {name}: {self.packet.getTxRxResult(result)}", _comm_kind(result), self.ids
            )
        return dt

    def _read_status(self, dxl_id: int, length: int) -> tuple[list[int], int, int]:
        """The status packet of ``dxl_id`` carrying exactly ``length`` data bytes: (data, result, error).

        The SDK's ``readRx``/``txRxPacket`` take the first packet with the right ID and slice ``length``
        bytes out of it whatever its size, so a late reply to an earlier request of another length (a
        timed-out state read) passes for this one and is misparsed (seen: garbage hardware-error bits, a
        "rebooted" boom). Here such a packet is dropped by its declared length (counted in
        :attr:`stale_replies`) and the wait goes on until the SDK's packet timeout. A status packet
        without data that reports an instruction error (the motor refusing the request) is accepted.
        """
        p2 = dxl_p2
        while True:
            rx, result = self.packet.rxPacket(self.port, False)
            if result != sdk.COMM_SUCCESS:
                return [], result, 0
            n_params = sdk.DXL_MAKEWORD(rx[p2.PKT_LENGTH_L], rx[p2.PKT_LENGTH_H]) - 4  # - instr, err, CRC
            refused = n_params == 0 and rx[p2.PKT_ERROR] & 0x7F
            if rx[p2.PKT_ID] == dxl_id and (n_params == length or refused):
                return (
                    list(rx[p2.PKT_PARAMETER0 + 1 : p2.PKT_PARAMETER0 + 1 + n_params]),
                    result,
                    rx[p2.PKT_ERROR],
                )
            self.stale_replies += 1

    def sync_read(self, names: tuple[str, ...], ids: tuple[int, ...] | None = None) -> SyncReadResult:
        """One GroupSyncRead of the contiguous block covering ``names`` from every motor."""
        ids = tuple(ids or self.ids)
        spans = [register(n) for n in names]
        start = min(a for a, _ in spans)
        length = max(a + s for a, s in spans) - start
        group = self._readers.get((start, length))
        if group is None:
            group = self._readers[(start, length)] = sdk.GroupSyncRead(self.port, self.packet, start, length)
            for i in ids:
                group.addParam(i)
        t0 = time.perf_counter()
        result = self._guard(group.txPacket)
        if result != sdk.COMM_SUCCESS:
            raise BusError(f"sync read: {self.packet.getTxRxResult(result)}", _comm_kind(result), ids)
        errors: dict[int, int] = {}
        group.last_result = False
        for i in ids:
            data, result, err = self._guard(self._read_status, i, length)
            if result != sdk.COMM_SUCCESS:
                raise BusError(
                    f"sync read, motor {i}: {self.packet.getTxRxResult(result)}", _comm_kind(result), (i,)
                )
            if len(data) != length:  # the motor refused the request (no data, an instruction error)
                raise BusError(f"sync read, motor {i}: {self.packet.getRxPacketError(err)}", "packet", (i,))
            group.data_dict[i] = data
            errors[i] = int(err)
        group.last_result = True
        latency = time.perf_counter() - t0
        values = {}
        for i in ids:
            row = {}
            for n, (a, s) in zip(names, spans, strict=True):
                raw = group.getData(i, a, s)
                row[n] = to_signed(raw, s) if n in SIGNED_REGISTERS else int(raw)
            values[i] = row
        return SyncReadResult(values, errors, latency)
