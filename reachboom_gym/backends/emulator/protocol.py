"""Dynamixel Protocol 2.0 framing: CRC-16, byte stuffing, packet building and stream parsing.

Packet: ``FF FF FD 00 | ID | LEN_L LEN_H | INST | PARAMS... | CRC_L CRC_H`` where LEN counts the
instruction byte, the (stuffed) parameters and the CRC. Inside INST..PARAMS every ``FF FF FD`` is
followed by an extra ``FD`` (byte stuffing) so the header never appears in the payload. The CRC is
CRC-16/BUYPASS (polynomial 0x8005, initial 0, not reflected) over everything before it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Final

HEADER: Final = b"\xff\xff\xfd\x00"
BROADCAST_ID: Final = 0xFE

# Instructions
PING: Final = 0x01
READ: Final = 0x02
WRITE: Final = 0x03
REBOOT: Final = 0x08
CLEAR: Final = 0x10
STATUS: Final = 0x55
SYNC_READ: Final = 0x82
SYNC_WRITE: Final = 0x83
FAST_SYNC_READ: Final = 0x8A
BULK_READ: Final = 0x92
BULK_WRITE: Final = 0x93

# Status error field (low 7 bits) and the alert bit
ERR_RESULT_FAIL: Final = 0x01
ERR_INSTRUCTION: Final = 0x02
ERR_CRC: Final = 0x03
ERR_DATA_RANGE: Final = 0x04
ERR_DATA_LENGTH: Final = 0x05
ERR_DATA_LIMIT: Final = 0x06
ERR_ACCESS: Final = 0x07
ALERT: Final = 0x80


def _make_table() -> list[int]:
    table = []
    for i in range(256):
        c = i << 8
        for _ in range(8):
            c = ((c << 1) ^ 0x8005) if c & 0x8000 else (c << 1)
        table.append(c & 0xFFFF)
    return table


_CRC_TABLE: Final = _make_table()


def crc16(data: bytes | bytearray, crc: int = 0) -> int:
    """CRC-16 of ``data`` as Protocol 2.0 computes it (continuing from ``crc``)."""
    for b in data:
        crc = ((crc << 8) ^ _CRC_TABLE[((crc >> 8) ^ b) & 0xFF]) & 0xFFFF
    return crc


def stuff(payload: bytes | bytearray) -> bytes:
    """Insert an ``FD`` after every ``FF FF FD`` in the payload (instruction + parameters)."""
    out = bytearray()
    for b in payload:
        out.append(b)
        if b == 0xFD and len(out) >= 3 and out[-3] == 0xFF and out[-2] == 0xFF:
            out.append(0xFD)
    return bytes(out)


def unstuff(payload: bytes | bytearray) -> bytes:
    """Remove the ``FD`` that follows every ``FF FF FD`` (inverse of :func:`stuff`)."""
    out = bytearray()
    i = 0
    while i < len(payload):
        b = payload[i]
        out.append(b)
        if b == 0xFD and len(out) >= 3 and out[-3] == 0xFF and out[-2] == 0xFF:
            if i + 1 < len(payload) and payload[i + 1] == 0xFD:
                i += 1
        i += 1
    return bytes(out)


def build_packet(
    dxl_id: int, instruction: int, params: bytes | bytearray = b"", stuffing: bool = True
) -> bytes:
    """A complete packet (header, id, length, instruction, stuffed params, CRC)."""
    body = bytes([instruction]) + bytes(params)
    if stuffing:
        body = stuff(body)
    length = len(body) + 2
    head = HEADER + bytes([dxl_id & 0xFF, length & 0xFF, length >> 8])
    pkt = head + body
    crc = crc16(pkt)
    return pkt + bytes([crc & 0xFF, crc >> 8])


def build_status(dxl_id: int, error: int, params: bytes | bytearray = b"") -> bytes:
    """A status packet (instruction 0x55, error byte, params)."""
    return build_packet(dxl_id, STATUS, bytes([error & 0xFF]) + bytes(params))


@dataclass(frozen=True)
class Packet:
    """A received packet.

    Attributes:
        id: device ID (254 = broadcast).
        instruction: instruction byte.
        params: unstuffed parameters.
        crc_ok: whether the CRC matched.
        raw: the bytes as received.
    """

    id: int
    instruction: int
    params: bytes
    crc_ok: bool
    raw: bytes


class PacketParser:
    """Incremental parser of a byte stream into :class:`Packet` s (resynchronises on garbage)."""

    def __init__(self, max_length: int = 1024) -> None:
        self._buf = bytearray()
        self.max_length = max_length
        self.discarded = 0

    def feed(self, data: bytes) -> list[Packet]:
        """Add received bytes; return the complete packets found so far."""
        self._buf.extend(data)
        out: list[Packet] = []
        while True:
            i = self._buf.find(HEADER)
            if i < 0:
                keep = 3 if len(self._buf) >= 3 else len(self._buf)
                self.discarded += len(self._buf) - keep
                del self._buf[: len(self._buf) - keep]
                return out
            if i:
                self.discarded += i
                del self._buf[:i]
            if len(self._buf) < 7:
                return out
            length = self._buf[5] | self._buf[6] << 8
            if length < 3 or length > self.max_length:
                self.discarded += 1
                del self._buf[:1]
                continue
            total = 7 + length
            if len(self._buf) < total:
                return out
            raw = bytes(self._buf[:total])
            del self._buf[:total]
            crc = raw[-2] | raw[-1] << 8
            ok = crc16(raw[:-2]) == crc
            body = unstuff(raw[7:-2])
            out.append(Packet(raw[4], body[0], bytes(body[1:]), ok, raw))
