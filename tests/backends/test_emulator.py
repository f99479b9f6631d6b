"""The real dynamixel_sdk against the Protocol 2.0 emulator on a pseudo-terminal."""

from __future__ import annotations

import time
from collections.abc import Iterator
from typing import Any

import dynamixel_sdk as sdk
import numpy as np
import pytest

from reachboom_gym.backends.dynamixel.bus import BusError, MotorBus
from reachboom_gym.backends.dynamixel.config import DynamixelConfig
from reachboom_gym.backends.emulator import EmulatorProcess, Fault
from reachboom_gym.backends.emulator import protocol as p
from reachboom_gym.model import BoomParams, gravity_torque

pytestmark = pytest.mark.hardware

STATE = ("Present_Load", "Present_Velocity", "Present_Position")


@pytest.fixture
def bus(emulator: EmulatorProcess, hw_config: DynamixelConfig) -> Iterator[MotorBus]:
    # A long latency term (reply timeout 2 x 150 + 2 ms): the raw bus has no retries, and the emulator
    # shares a virtual machine whose vCPUs are descheduled by the host for up to ~160 ms at a time (an
    # SDK-default 16 ms term, 34 ms timeout, timed out ~1 run in 10; 50 ms, a 102 ms timeout, still
    # timed out in one CI run of many; a real bus has no such stalls).
    b = MotorBus(emulator.port, hw_config.baudrate, hw_config.ids, latency_ms=150.0)
    b.open()
    for i in hw_config.ids:
        b.write("Return_Delay_Time", i, 0)
    yield b
    b.close()


def test_ping_read_write(bus: MotorBus, emulator: EmulatorProcess) -> None:
    assert [bus.ping(i) for i in (1, 2, 3)] == [1060, 1060, 1060]
    bus.write("LED", 2, 1)
    assert emulator.register(2, "LED") == 1 and bus.read("LED", 2) == 1
    assert bus.read("Velocity_Limit", 1) == 265
    with pytest.raises(BusError, match="no status packet") as e:
        bus.ping(9)
    assert e.value.kind == "timeout"


def test_eeprom_write_with_torque_on_is_an_access_error(bus: MotorBus, emulator: EmulatorProcess) -> None:
    bus.write("Operating_Mode", 1, 1)  # torque off: fine
    bus.write("Torque_Enable", 1, 1)
    with pytest.raises(BusError, match="not available to target address") as e:
        bus.write("Operating_Mode", 1, 3)
    assert e.value.kind == "packet"
    assert emulator.register(1, "Operating_Mode") == 1
    with pytest.raises(BusError, match="not available"):
        bus.write("Present_Position", 1, 0)  # read-only


def test_goal_velocity_beyond_limit_is_refused(bus: MotorBus, emulator: EmulatorProcess) -> None:
    bus.write("Velocity_Limit", 3, 100)
    with pytest.raises(BusError, match="exceeds the limit"):
        bus.write("Goal_Velocity", 3, 101)
    bus.write("Goal_Velocity", 3, -100)
    assert emulator.register(3, "Goal_Velocity") == -100


def test_sync_write_sync_read_and_motion(bus: MotorBus, emulator: EmulatorProcess) -> None:
    for i in (1, 2, 3):
        bus.write("Operating_Mode", i, 1)
        bus.write("Profile_Acceleration", i, 0)
        bus.write("Torque_Enable", i, 1)
    p0 = bus.sync_read(STATE).values
    bus.sync_write("Goal_Velocity", {1: 20, 2: -20, 3: 200})
    t0 = time.perf_counter()
    time.sleep(0.5)
    res = bus.sync_read(STATE)
    elapsed = time.perf_counter() - t0  # the sleep may overshoot by tens of ms on a busy machine
    assert all(e == 0 for e in res.errors.values())
    v = {i: res.values[i]["Present_Velocity"] for i in (1, 2, 3)}
    assert v[1] == pytest.approx(20, abs=1) and v[2] == pytest.approx(-20, abs=1)
    assert 150 < v[3] <= 200  # the gravity load lowers the boom motor's top speed
    moved = res.values[1]["Present_Position"] - p0[1]["Present_Position"]
    ticks_per_s = 20 * 0.229 / 60 * 4096
    assert moved == pytest.approx(elapsed * ticks_per_s, rel=0.2)  # less the velocity loop's lag
    # FAST_SYNC_READ (one packet for all motors) and BULK_READ give the same positions
    fast = sdk.GroupSyncRead(bus.port, bus.packet, 132, 4)
    bulk = sdk.GroupBulkRead(bus.port, bus.packet)
    for i in (1, 2, 3):
        fast.addParam(i)
        bulk.addParam(i, 132, 4)
    bus.sync_write("Goal_Velocity", {1: 0, 2: 0, 3: 0})
    time.sleep(0.2)
    assert fast.fastSyncRead() == sdk.COMM_SUCCESS
    assert bulk.txRxPacket() == sdk.COMM_SUCCESS
    slow = bus.sync_read(("Present_Position",)).values
    for i in (1, 2, 3):
        a, b = fast.getData(i, 132, 4), bulk.getData(i, 132, 4)
        assert abs(int(np.int32(np.uint32(a))) - slow[i]["Present_Position"]) <= 2
        assert abs(int(np.int32(np.uint32(b))) - slow[i]["Present_Position"]) <= 2


def test_profile_acceleration_ramps_velocity(bus: MotorBus, emulator: EmulatorProcess) -> None:
    bus.write("Operating_Mode", 1, 1)
    bus.write("Profile_Acceleration", 1, 10)  # 2146 rev/min^2 -> 100 units (22.9 rpm) take ~0.64 s
    bus.write("Torque_Enable", 1, 1)
    bus.write("Goal_Velocity", 1, 100)
    time.sleep(0.3)
    mid = bus.read("Present_Velocity", 1)
    time.sleep(0.6)
    end = bus.read("Present_Velocity", 1)
    assert 25 < mid < 75 and end == pytest.approx(100, abs=2)


def test_present_load_shows_gravity(hw_config: DynamixelConfig) -> None:
    q = np.array([0.0, 0.6, 0.8])  # boom tilted: theta2 must hold the gravity moment
    with EmulatorProcess(hw_config, q0=q) as emu:
        b = MotorBus(emu.port, hw_config.baudrate, hw_config.ids, 50.0)  # no retries: see the bus fixture
        b.open()
        for i in (1, 2, 3):
            b.write("Operating_Mode", i, 1)
            b.write("Torque_Enable", i, 1)
        time.sleep(0.1)
        loads = b.sync_read(("Present_Load",)).values
        b.close()
    g = gravity_torque(q, BoomParams())
    expected_t2 = 1000 * g[1] / 1.5
    assert loads[2]["Present_Load"] == pytest.approx(expected_t2, abs=15)
    expected_d3 = 1000 * g[2] * hw_config.joints[2].calibration.length_per_turn / (2 * np.pi) / 1.5
    assert loads[3]["Present_Load"] == pytest.approx(expected_d3, abs=5)


def test_reboot_loses_multi_turn_position(bus: MotorBus, emulator: EmulatorProcess) -> None:
    emulator.set_joints([0.0, 0.0, 0.8])  # 14863 ticks: 3.6 turns of the deployer
    before = bus.read("Present_Position", 3)
    bus.write("Torque_Enable", 3, 1)
    bus.write("LED", 3, 1)
    bus.reboot(3)
    after = bus.read("Present_Position", 3)
    assert before > 4096 and 0 <= after < 4096 and after == before % 4096
    assert bus.read("Torque_Enable", 3) == 0 and bus.read("LED", 3) == 0
    assert emulator.joint_state()[2] == pytest.approx(0.8, abs=1e-3)  # the boom did not move


def test_bus_watchdog_stops_a_silent_host(bus: MotorBus, emulator: EmulatorProcess) -> None:
    bus.write("Operating_Mode", 1, 1)
    bus.write("Torque_Enable", 1, 1)
    bus.write("Bus_Watchdog", 1, 5)  # 100 ms
    bus.write("Goal_Velocity", 1, 50)
    time.sleep(0.3)  # host silent
    assert emulator.register(1, "Bus_Watchdog") == -1
    assert bus.read("Present_Velocity", 1) == 0
    with pytest.raises(BusError, match="out of range"):
        bus.write("Goal_Velocity", 1, 10)  # goal values are read-only until cleared
    bus.write("Bus_Watchdog", 1, 0)
    bus.write("Goal_Velocity", 1, 10)


def test_tripped_watchdog_keeps_goal_refuses_writes_until_zero(
    bus: MotorBus, emulator: EmulatorProcess
) -> None:
    """e-Manual Bus Watchdog(98): a trip stops the motor at once and reads -1; goal values refuse writes
    (Data Range Error) until 0 is written; the Goal Velocity register keeps its value, so after the
    clear the motor follows it again unless the host writes a new one."""
    bus.write("Operating_Mode", 1, 1)
    bus.write("Torque_Enable", 1, 1)
    bus.write("Goal_Velocity", 1, 60)
    bus.write("Bus_Watchdog", 1, 5)  # 100 ms
    time.sleep(0.4)
    assert emulator.register(1, "Bus_Watchdog") == -1 and bus.read("Present_Velocity", 1) == 0
    assert bus.read("Goal_Velocity", 1) == 60
    bus.write("Bus_Watchdog", 1, 10)  # only 0 clears the error
    assert bus.read("Bus_Watchdog", 1) == -1
    with pytest.raises(BusError, match="out of range"):
        bus.write("Goal_Velocity", 1, 0)
    bus.write("Bus_Watchdog", 1, 0)
    time.sleep(0.3)
    assert bus.read("Present_Velocity", 1) > 30  # the old goal again: the host must write a new one
    bus.write("Goal_Velocity", 1, 0)


def test_baud_rate_id_and_collisions(emulator_factory: EmulatorProcess) -> None:
    """Motors answer only at their own Baud Rate(8); an ID(7)/Baud Rate(8) write answers from the old ID
    at the old rate, then takes effect; motors sharing an ID collide; EEPROM survives a reboot."""
    emu = emulator_factory
    at_1m = MotorBus(emu.port, 1_000_000, (1,), latency_ms=20.0)
    at_1m.open()
    with pytest.raises(BusError) as e:
        at_1m.ping(1)
    assert e.value.kind == "timeout"  # factory motors listen at 57600
    at_1m.close()
    b = MotorBus(emu.port, 57600, (1,), latency_ms=20.0)
    b.open()
    try:
        with pytest.raises(BusError) as e:
            b.ping(1)
        assert e.value.kind in ("corrupt", "timeout")  # three motors at ID 1 answer at once
        emu.connect([2])
        assert b.ping(1) == 1060
        b.write("Homing_Offset", 1, 1000)
        present = b.read("Present_Position", 1)
        b.write("ID", 1, 9)
        assert b.ping(9) == 1060 and emu.motor_register(2, "ID") == 9
        b.write("Baud_Rate", 9, 3)
        with pytest.raises(BusError):
            b.ping(9)
        b.set_baudrate(1_000_000)
        assert b.ping(9) == 1060
        b.reboot(9)
        time.sleep(0.05)
        assert b.ping(9) == 1060  # ID and baud rate are EEPROM: kept
        assert b.read("Homing_Offset", 9) == 1000  # EEPROM too; the turn count is lost:
        after = b.read("Present_Position", 9) - 1000
        assert 0 <= after < 4096 and after == (present - 1000) % 4096
    finally:
        b.close()
    s = emu.stats()
    assert s["collisions"] >= 1 and s["unheard"] >= 2


def test_homing_offset_shifts_present_position(bus: MotorBus, emulator: EmulatorProcess) -> None:
    before = bus.read("Present_Position", 2)
    bus.write("Homing_Offset", 2, -500)
    assert bus.read("Present_Position", 2) == before - 500  # Present = Actual + Homing Offset


def test_overload_latches_alert(bus: MotorBus, emulator: EmulatorProcess) -> None:
    bus.write("Torque_Enable", 2, 1)
    emulator.inject(Fault("overload", ids=(2,)))
    time.sleep(0.05)
    res = bus.sync_read(("Present_Position",))
    assert res.errors[2] & 0x80 and not res.errors[1] & 0x80
    assert bus.read("Hardware_Error_Status", 2) == 1 << 5
    assert emulator.register(2, "Torque_Enable") == 0
    bus.write("Torque_Enable", 2, 1)  # refused silently: only a reboot clears a shutdown
    assert emulator.register(2, "Torque_Enable") == 0
    bus.reboot(2)
    assert bus.read("Hardware_Error_Status", 2) == 0


def test_reply_faults(bus: MotorBus, emulator: EmulatorProcess) -> None:
    emulator.inject(Fault("drop", ids=(2,)))
    with pytest.raises(BusError) as e:
        bus.sync_read(STATE)
    assert e.value.kind == "timeout" and e.value.ids == (2,)
    bus.sync_read(STATE)  # next one is clean
    emulator.inject(Fault("corrupt_crc", ids=(3,)))
    with pytest.raises(BusError) as e:
        bus.read("Present_Position", 3)
    assert e.value.kind in ("corrupt", "timeout")
    emulator.inject(Fault("delay", ids=(1,), delay_s=0.005))
    t0 = time.perf_counter()
    bus.read("Present_Position", 1)
    assert time.perf_counter() - t0 >= 0.005
    s = emulator.stats()
    assert (s["dropped"], s["corrupted"], s["delayed"]) == (1, 1, 1)


def test_late_reply_of_an_earlier_read_is_not_misparsed(
    emulator: EmulatorProcess, hw_config: DynamixelConfig
) -> None:
    """A READ times out and its reply arrives late, during the next READ of another length. The SDK's
    ``readTxRx`` takes that packet (right ID) and slices its bytes as the answer -- here the low byte of
    Present Position read as Return Delay Time. ``MotorBus.read`` drops it by its declared length and
    returns the real answer."""
    from reachboom_gym.backends.dynamixel.control_table import register

    b = MotorBus(emulator.port, hw_config.baudrate, hw_config.ids, latency_ms=2.0)
    b.open()
    try:
        b.write("Return_Delay_Time", 1, 0)
        low_byte = emulator.register(1, "Present_Position") & 0xFF
        assert low_byte != 0  # theta1 at 1556 ticks: 0x14

        def after_a_late_reply(read: Any) -> Any:
            # the position reply comes 0.1 s late: after the 6 ms timeout and the next request
            emulator.inject(Fault("delay", ids=(1,), delay_s=0.1))
            b.port.latency_ms = 2.0
            with pytest.raises(BusError) as e:
                b.read("Present_Position", 1)
            assert e.value.kind == "timeout"
            b.port.latency_ms = 150.0  # the next request waits long enough to see the late packet
            return read()

        addr, _ = register("Return_Delay_Time")
        value, result, _ = after_a_late_reply(lambda: b.packet.read1ByteTxRx(b.port, 1, addr))
        assert result == sdk.COMM_SUCCESS and value == low_byte  # the SDK's misparse, reproduced
        b.recover()
        time.sleep(0.15)  # let the real reply of that read drain
        stale = b.stale_replies
        assert after_a_late_reply(lambda: b.read("Return_Delay_Time", 1)) == 0
        assert b.stale_replies == stale + 1
        # a write's status (no data) is not taken from a late read reply either
        after_a_late_reply(lambda: b.write("LED", 1, 1))
        assert b.stale_replies == stale + 2 and emulator.register(1, "LED") == 1
    finally:
        b.close()


def test_corrupted_instruction_gets_a_crc_error_status(emulator: EmulatorProcess) -> None:
    import os

    fd = os.open(emulator.port, os.O_RDWR | os.O_NOCTTY)
    try:
        pkt = bytearray(p.build_packet(1, p.PING))
        pkt[-1] ^= 1
        os.write(fd, bytes(pkt))
        deadline, buf = time.time() + 2, b""
        while time.time() < deadline and len(buf) < 11:
            time.sleep(0.01)
            buf += os.read(fd, 64)
    finally:
        os.close(fd)
    (status,) = p.PacketParser().feed(buf)
    assert status.crc_ok and status.instruction == p.STATUS and status.params[0] == p.ERR_CRC


def test_port_vanishes(bus: MotorBus, emulator: EmulatorProcess) -> None:
    emulator.inject(Fault("vanish"))
    time.sleep(0.05)
    with pytest.raises(BusError) as e:
        for _ in range(3):
            bus.sync_read(STATE)
    assert e.value.kind in ("port", "timeout")
    assert emulator.stats()["port_open"] is False


def test_bytes_per_cycle_matches_the_wire(bus: MotorBus, emulator: EmulatorProcess) -> None:
    """The benchmark's bus-time arithmetic counts the bytes the emulator really sees per cycle."""
    from studies.benchmarks.hardware import bytes_per_cycle

    before = emulator.stats()
    for _ in range(10):
        bus.sync_write("Goal_Velocity", {1: 0, 2: 0, 3: 0})
        bus.sync_read(STATE)
    after = emulator.stats()
    b = bytes_per_cycle()
    assert (after["bytes_in"] - before["bytes_in"]) == 10 * (b["sync_write"] + b["sync_read"])
    assert (after["bytes_out"] - before["bytes_out"]) == 10 * b["replies"]


def test_budget_counts_the_bytes_the_emulator_sees(bus: MotorBus, emulator: EmulatorProcess) -> None:
    """The bus budget's cycle and health-check byte counts are what crosses the wire."""
    from reachboom_gym.backends.dynamixel.budget import cycle_bytes, health_bytes

    s0 = emulator.stats()
    bus.sync_write("Goal_Velocity", {1: 0, 2: 0, 3: 0})
    bus.sync_read(STATE)
    s1 = emulator.stats()
    bus.sync_read(("Torque_Enable", "LED", "Hardware_Error_Status"))
    bus.sync_read(("Bus_Watchdog",))
    s2 = emulator.stats()
    wire = {
        k: (s1[f"bytes_{k}"] - s0[f"bytes_{k}"], s2[f"bytes_{k}"] - s1[f"bytes_{k}"]) for k in ("in", "out")
    }
    assert wire["in"][0] + wire["out"][0] == cycle_bytes() == 109
    assert wire["in"][1] + wire["out"][1] == health_bytes() == 124
