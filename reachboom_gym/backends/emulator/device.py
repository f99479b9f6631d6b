"""One emulated XL430-W250-T: its control-table memory, access rules and velocity-mode motor.

The motor model (velocity control mode, operating mode 1):

* the velocity trajectory ramps toward Goal Velocity at Profile Acceleration (0 = a step);
* the shaft speed follows the trajectory through a first-order velocity loop (time constant
  ``tau_velocity``) and saturates on the motor's torque-speed line,
  |omega| <= omega_no_load * (1 - |tau_load| / tau_stall);
* Present Load is the torque the motor delivers (gravity + inertia + viscous friction, computed by
  the bus from the boom model) in 0.1 % of the stall torque; a load above the stall torque for longer
  than ``overload_time`` trips the Overload error (torque off, Alert bit set) like the real firmware.

Present Position is multi-turn in velocity mode (Actual Position + Homing Offset(20)); a reboot keeps
the shaft where it is and the EEPROM (ID, baud rate, mode, limits, homing offset), restarts the turn
counter inside [0, 4095] (the multi-turn position is lost) and resets RAM.

Bus Watchdog(98), as the e-Manual states it: 0 disables it and clears its error, 1..127 arms it (20 ms
units) while Torque Enable is 1; when no instruction packet arrives for that long the motor stops at
once (Profile Acceleration applied as 0) and the register reads -1; the goal values (Goal PWM, Goal
Velocity, Goal Position) then refuse writes with a Data Range Error until 0 is written. The goal
registers keep what they held: after the error is cleared the motor follows its old Goal Velocity
again unless the host writes a new one. A latched hardware error keeps torque off (writing Torque
Enable 1 is ignored) until a reboot. An ID(7) or Baud Rate(8) write (torque off) answers from the old
ID at the old baud rate and takes effect after the status packet.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from reachboom_gym.backends.dynamixel.control_table import (
    BAUD_RATES,
    BUS_WATCHDOG_UNIT_S,
    CONTROL_TABLE_SIZE,
    EEPROM_END,
    OPERATING_MODES,
    RPM2_PER_ACCEL_UNIT,
    RPM_PER_VELOCITY_UNIT,
    SIGNED_REGISTERS,
    TICKS_PER_TURN,
    WRITABLE_REGISTERS,
    XL430_CONTROL_TABLE,
    XL430_W250_MODEL_NUMBER,
    to_signed,
    to_unsigned,
)
from reachboom_gym.backends.emulator import protocol as p

TICKS_S_PER_VEL_UNIT = RPM_PER_VELOCITY_UNIT / 60.0 * TICKS_PER_TURN
TICKS_S2_PER_ACC_UNIT = RPM2_PER_ACCEL_UNIT / 3600.0 * TICKS_PER_TURN

#: Factory defaults of the registers the emulator initialises (others are 0).
DEFAULTS: dict[str, int] = {
    "Model_Number": XL430_W250_MODEL_NUMBER,
    "Firmware_Version": 46,
    "Baud_Rate": 1,
    "Return_Delay_Time": 250,
    "Operating_Mode": 3,
    "Secondary_ID": 255,
    "Protocol_Type": 2,
    "Moving_Threshold": 10,
    "Temperature_Limit": 72,
    "Max_Voltage_Limit": 140,
    "Min_Voltage_Limit": 60,
    "PWM_Limit": 885,
    "Velocity_Limit": 265,
    "Max_Position_Limit": 4095,
    "Shutdown": 52,
    "Status_Return_Level": 2,
    "Velocity_I_Gain": 1000,
    "Velocity_P_Gain": 100,
    "Position_D_Gain": 4000,
    "Position_P_Gain": 640,
    "Present_Input_Voltage": 120,
    "Present_Temperature": 35,
}
_EEPROM_NAMES = [n for n, (a, _) in XL430_CONTROL_TABLE.items() if a < EEPROM_END]
_BY_ADDRESS = {a: (n, s) for n, (a, s) in XL430_CONTROL_TABLE.items()}
_GOAL_REGISTERS = {"Goal_PWM", "Goal_Velocity", "Goal_Position"}


@dataclass
class MotorPhysics:
    """Motor constants of the model (XL430-W250-T at 12 V)."""

    no_load_speed_rpm: float = 61.0
    stall_torque: float = 1.5
    tau_velocity: float = 0.015
    overload_time: float = 1.0


@dataclass
class Device:
    """An emulated XL430 on the bus.

    Attributes:
        id: bus ID (also stored in its ID register).
        shaft_ticks: true shaft angle in ticks (continuous; the plant's truth).
        velocity: shaft speed, ticks/s.
        load_torque: torque the motor delivers, N*m (set by the bus each physics step).
    """

    id: int
    physics: MotorPhysics = field(default_factory=MotorPhysics)
    shaft_ticks: float = 0.0
    velocity: float = 0.0
    trajectory: float = 0.0
    load_torque: float = 0.0
    counter_base: float = 0.0
    watchdog_tripped: bool = False
    overload_timer: float = 0.0
    max_abs_goal_velocity: int = 0
    rejected_writes: int = 0
    #: whether the motor is plugged into the bus (a disconnected one hears and answers nothing)
    connected: bool = True
    #: when this motor last heard an instruction packet (its Bus Watchdog counts from here), s
    last_heard: float = -math.inf
    mem: bytearray = field(default_factory=lambda: bytearray(CONTROL_TABLE_SIZE))

    def __post_init__(self) -> None:
        for name, value in DEFAULTS.items():
            self.set(name, value)
        self.set("ID", self.id)

    # ---- raw register access -------------------------------------------------------------
    def get(self, name: str) -> int:
        """Register value (signed where the register is signed)."""
        addr, size = XL430_CONTROL_TABLE[name]
        v = int.from_bytes(self.mem[addr : addr + size], "little")
        return to_signed(v, size) if name in SIGNED_REGISTERS else v

    def set(self, name: str, value: int) -> None:
        """Store a register value (no access checks: the firmware's own writes)."""
        addr, size = XL430_CONTROL_TABLE[name]
        self.mem[addr : addr + size] = to_unsigned(int(value), size).to_bytes(size, "little")

    @property
    def baudrate(self) -> int:
        """The bus speed this motor listens at, bit/s (its Baud Rate(8) register)."""
        return BAUD_RATES.get(self.get("Baud_Rate"), 0)

    @property
    def torque_on(self) -> bool:
        """Torque Enable (64) == 1."""
        return self.mem[XL430_CONTROL_TABLE["Torque_Enable"][0]] == 1

    @property
    def hardware_error(self) -> int:
        """Hardware Error Status (70)."""
        return self.mem[XL430_CONTROL_TABLE["Hardware_Error_Status"][0]]

    def error_byte(self, err: int = 0) -> int:
        """Status-packet error byte: ``err`` plus the Alert bit if a hardware error is latched."""
        return err | (p.ALERT if self.hardware_error else 0)

    # ---- host reads / writes -------------------------------------------------------------
    def refresh(self, now: float) -> None:
        """Publish the motor state into the Present_* registers."""
        present = round(self.shaft_ticks - self.counter_base) + self.get("Homing_Offset")
        self.set("Present_Position", present)
        self.set("Present_Velocity", round(self.velocity / TICKS_S_PER_VEL_UNIT))
        self.set("Velocity_Trajectory", round(self.trajectory / TICKS_S_PER_VEL_UNIT))
        load = round(1000.0 * self.load_torque / self.physics.stall_torque) if self.torque_on else 0
        self.set("Present_Load", max(-1000, min(1000, load)))
        self.set("Moving", int(abs(self.velocity) / TICKS_S_PER_VEL_UNIT > self.get("Moving_Threshold")))
        self.set("Realtime_Tick", int(now * 1000.0) % 32768)

    def read(self, address: int, length: int, now: float) -> tuple[int, bytes]:
        """(error, data) of a READ of ``length`` bytes at ``address``."""
        if length < 1 or address < 0 or address + length > CONTROL_TABLE_SIZE:
            return p.ERR_ACCESS, b""
        self.refresh(now)
        return 0, bytes(self.mem[address : address + length])

    def write(self, address: int, data: bytes) -> int:
        """Apply a host WRITE; returns the status error (0 = ok). Nothing is applied on error."""
        end = address + len(data)
        regs = []
        a = address
        while a < end:
            if a not in _BY_ADDRESS:
                return p.ERR_ACCESS
            name, size = _BY_ADDRESS[a]
            if a + size > end:
                return p.ERR_DATA_LENGTH
            regs.append((name, a, size))
            a += size
        values = {}
        for name, a, size in regs:
            if name not in WRITABLE_REGISTERS:
                return p.ERR_ACCESS
            if a < EEPROM_END and self.torque_on:
                return p.ERR_ACCESS
            raw = int.from_bytes(data[a - address : a - address + size], "little")
            v = to_signed(raw, size) if name in SIGNED_REGISTERS else raw
            err = self._check_value(name, v)
            if err:
                self.rejected_writes += 1
                return err
            values[name] = v
        for name, v in values.items():
            self._apply(name, v)
        return 0

    def _check_value(self, name: str, v: int) -> int:
        if name in _GOAL_REGISTERS and self.watchdog_tripped:
            return p.ERR_DATA_RANGE
        if name == "Goal_Velocity" and abs(v) > self.get("Velocity_Limit"):
            return p.ERR_DATA_LIMIT
        ranges = {
            "Torque_Enable": (0, 1),
            "LED": (0, 1),
            "Operating_Mode": (0, 16),
            "Bus_Watchdog": (0, 127),
            "Velocity_Limit": (0, 1023),
            "Profile_Acceleration": (0, 32767),
            "Profile_Velocity": (0, 32767),
            "Return_Delay_Time": (0, 254),
            "Baud_Rate": (0, 7),
            "Status_Return_Level": (0, 2),
            "ID": (0, 252),
        }
        if name in ranges and not ranges[name][0] <= v <= ranges[name][1]:
            return p.ERR_DATA_RANGE
        if name == "Operating_Mode" and v not in OPERATING_MODES.values():
            return p.ERR_DATA_RANGE
        return 0

    def _apply(self, name: str, v: int) -> None:
        if name == "Torque_Enable" and v == 1 and self.hardware_error:
            return  # only a reboot re-enables torque after a shutdown
        if name == "Bus_Watchdog" and v == 0:
            self.watchdog_tripped = False
        elif name == "Bus_Watchdog" and self.watchdog_tripped:
            return  # only 0 clears the error; the register keeps reading -1
        if name == "Goal_Velocity":
            self.max_abs_goal_velocity = max(self.max_abs_goal_velocity, abs(v))
        if name == "Torque_Enable" and v == 1 and not self.torque_on:
            self.trajectory = self.velocity
        if name == "ID":
            self.id = v
        self.set(name, v)

    # ---- events --------------------------------------------------------------------------
    def reboot(self) -> None:
        """Firmware restart: RAM to defaults, torque off, errors cleared, turn counter restarted."""
        eeprom = {n: self.get(n) for n in _EEPROM_NAMES}
        self.mem[:] = bytes(CONTROL_TABLE_SIZE)
        for name, value in DEFAULTS.items():
            self.set(name, value)
        for n, v in eeprom.items():
            self.set(n, v)
        self.watchdog_tripped = False
        self.overload_timer = 0.0
        self.trajectory = 0.0
        turns_ticks = math.floor(self.shaft_ticks / TICKS_PER_TURN) * TICKS_PER_TURN
        self.counter_base = float(turns_ticks)

    def clear_multi_turn(self) -> None:
        """CLEAR instruction: Present Position back inside one turn (motor must be stopped)."""
        self.counter_base = float(math.floor(self.shaft_ticks / TICKS_PER_TURN) * TICKS_PER_TURN)

    def shutdown(self, error_bit: int) -> None:
        """Latch a hardware error and turn torque off (the Shutdown(63) behaviour)."""
        self.set("Hardware_Error_Status", self.hardware_error | (1 << error_bit))
        self.set("Torque_Enable", 0)

    # ---- physics -------------------------------------------------------------------------
    def watchdog(self, now: float, last_packet: float) -> bool:
        """Trip the Bus Watchdog if torque is on and the bus has been silent too long (True if tripped)."""
        wd = self.get("Bus_Watchdog")
        if wd > 0 and self.torque_on and now - last_packet > wd * BUS_WATCHDOG_UNIT_S:
            self.watchdog_tripped = True
            self.set("Bus_Watchdog", -1)
            self.trajectory = 0.0  # stops at once; Goal Velocity keeps its value (read-only now)
            return True
        return False

    def step(self, dt: float, gravity_torque: float) -> None:
        """Advance the shaft by ``dt`` s with the external (gravity) torque it must hold, N*m."""
        ph = self.physics
        if self.torque_on and self.get("Operating_Mode") == OPERATING_MODES["velocity"]:
            goal = 0.0 if self.watchdog_tripped else self.get("Goal_Velocity") * TICKS_S_PER_VEL_UNIT
            acc_units = self.get("Profile_Acceleration")
            if acc_units == 0 or self.watchdog_tripped:
                self.trajectory = goal
            else:
                step = acc_units * TICKS_S2_PER_ACC_UNIT * dt
                self.trajectory += max(-step, min(step, goal - self.trajectory))
            vmax = ph.no_load_speed_rpm / 60.0 * TICKS_PER_TURN
            vsat = vmax * max(0.0, 1.0 - abs(gravity_torque) / ph.stall_torque)
            target = max(-vsat, min(vsat, self.trajectory))
            self.velocity += (target - self.velocity) * (1.0 - math.exp(-dt / ph.tau_velocity))
            if abs(self.load_torque) >= ph.stall_torque:
                self.overload_timer += dt
                if self.overload_timer > ph.overload_time:
                    self.shutdown(5)
            else:
                self.overload_timer = 0.0
        else:
            self.velocity *= math.exp(-dt / 0.01)  # the 258:1 gearbox holds the joint
            self.trajectory = 0.0
        self.shaft_ticks += self.velocity * dt
