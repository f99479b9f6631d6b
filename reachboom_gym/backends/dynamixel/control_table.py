"""The XL430-W250-T control table (Protocol 2.0) as data, with its units and operating modes.

Source: ROBOTIS e-Manual, XL430-W250-T control table (firmware v45). Every address the backend or
the emulator touches comes from :data:`XL430_CONTROL_TABLE`; nothing else in the package spells
an address. Addresses 0..63 are EEPROM (writable only with torque off), 64.. are RAM.
"""

from __future__ import annotations

from typing import Final

#: Model number of the XL430-W250 (register ``Model_Number``).
XL430_W250_MODEL_NUMBER: Final = 1060

#: {register name: (address, size in bytes)}.
XL430_CONTROL_TABLE: Final[dict[str, tuple[int, int]]] = {
    # EEPROM
    "Model_Number": (0, 2),
    "Model_Information": (2, 4),
    "Firmware_Version": (6, 1),
    "ID": (7, 1),
    "Baud_Rate": (8, 1),
    "Return_Delay_Time": (9, 1),
    "Drive_Mode": (10, 1),
    "Operating_Mode": (11, 1),
    "Secondary_ID": (12, 1),
    "Protocol_Type": (13, 1),
    "Homing_Offset": (20, 4),
    "Moving_Threshold": (24, 4),
    "Temperature_Limit": (31, 1),
    "Max_Voltage_Limit": (32, 2),
    "Min_Voltage_Limit": (34, 2),
    "PWM_Limit": (36, 2),
    "Velocity_Limit": (44, 4),
    "Max_Position_Limit": (48, 4),
    "Min_Position_Limit": (52, 4),
    "Startup_Configuration": (60, 1),
    "Shutdown": (63, 1),
    # RAM
    "Torque_Enable": (64, 1),
    "LED": (65, 1),
    "Status_Return_Level": (68, 1),
    "Registered_Instruction": (69, 1),
    "Hardware_Error_Status": (70, 1),
    "Velocity_I_Gain": (76, 2),
    "Velocity_P_Gain": (78, 2),
    "Position_D_Gain": (80, 2),
    "Position_I_Gain": (82, 2),
    "Position_P_Gain": (84, 2),
    "Feedforward_2nd_Gain": (88, 2),
    "Feedforward_1st_Gain": (90, 2),
    "Bus_Watchdog": (98, 1),
    "Goal_PWM": (100, 2),
    "Goal_Velocity": (104, 4),
    "Profile_Acceleration": (108, 4),
    "Profile_Velocity": (112, 4),
    "Goal_Position": (116, 4),
    "Realtime_Tick": (120, 2),
    "Moving": (122, 1),
    "Moving_Status": (123, 1),
    "Present_PWM": (124, 2),
    "Present_Load": (126, 2),
    "Present_Velocity": (128, 4),
    "Present_Position": (132, 4),
    "Velocity_Trajectory": (136, 4),
    "Position_Trajectory": (140, 4),
    "Present_Input_Voltage": (144, 2),
    "Present_Temperature": (146, 1),
    "Backup_Ready": (147, 1),
}

#: Registers holding two's-complement signed values.
SIGNED_REGISTERS: Final = frozenset(
    {
        "Homing_Offset",
        "Bus_Watchdog",
        "Goal_PWM",
        "Goal_Velocity",
        "Goal_Position",
        "Present_PWM",
        "Present_Load",
        "Present_Velocity",
        "Present_Position",
        "Velocity_Trajectory",
        "Position_Trajectory",
    }
)

#: Registers a host may write (everything else is read-only).
WRITABLE_REGISTERS: Final = frozenset(
    {
        "ID",
        "Baud_Rate",
        "Return_Delay_Time",
        "Drive_Mode",
        "Operating_Mode",
        "Secondary_ID",
        "Protocol_Type",
        "Homing_Offset",
        "Moving_Threshold",
        "Temperature_Limit",
        "Max_Voltage_Limit",
        "Min_Voltage_Limit",
        "PWM_Limit",
        "Velocity_Limit",
        "Max_Position_Limit",
        "Min_Position_Limit",
        "Startup_Configuration",
        "Shutdown",
        "Torque_Enable",
        "LED",
        "Status_Return_Level",
        "Velocity_I_Gain",
        "Velocity_P_Gain",
        "Position_D_Gain",
        "Position_I_Gain",
        "Position_P_Gain",
        "Feedforward_2nd_Gain",
        "Feedforward_1st_Gain",
        "Bus_Watchdog",
        "Goal_PWM",
        "Goal_Velocity",
        "Profile_Acceleration",
        "Profile_Velocity",
        "Goal_Position",
    }
)

#: First RAM address; everything below is EEPROM (writable only with torque off).
EEPROM_END: Final = 64
#: Size of the emulated control table memory, bytes.
CONTROL_TABLE_SIZE: Final = 662

#: Operating Mode (11) values.
OPERATING_MODES: Final[dict[str, int]] = {
    "velocity": 1,
    "position": 3,
    "extended_position": 4,
    "pwm": 16,
}

#: Baud Rate (8) register value -> bit/s.
BAUD_RATES: Final[dict[int, int]] = {
    0: 9600,
    1: 57600,
    2: 115200,
    3: 1_000_000,
    4: 2_000_000,
    5: 3_000_000,
    6: 4_000_000,
    7: 4_500_000,
}

#: Hardware Error Status (70) bit -> name (X series; bits 1, 6, 7 unused).
HARDWARE_ERROR_BITS: Final[dict[int, str]] = {
    0: "input_voltage",
    2: "overheating",
    3: "motor_encoder",
    4: "electrical_shock",
    5: "overload",
}

#: Resolutions (e-Manual units).
TICKS_PER_TURN: Final = 4096
RPM_PER_VELOCITY_UNIT: Final = 0.229
PERCENT_PER_LOAD_UNIT: Final = 0.1
RPM2_PER_ACCEL_UNIT: Final = 214.577  # Profile Acceleration in velocity-based profile, rev/min^2
BUS_WATCHDOG_UNIT_S: Final = 0.020
VELOCITY_LIMIT_MAX: Final = 1023
PROFILE_ACCEL_MAX: Final = 32767


def register(name: str) -> tuple[int, int]:
    """(address, size) of a control-table register, or ``ValueError`` naming the known ones."""
    try:
        return XL430_CONTROL_TABLE[name]
    except KeyError:
        raise ValueError(f"unknown XL430 register {name!r}; known: {sorted(XL430_CONTROL_TABLE)}") from None


def decode_hardware_error(status: int) -> list[str]:
    """Names of the bits set in a Hardware Error Status (70) byte (unknown bits as ``bit<k>``)."""
    if not 0 <= int(status) <= 0xFF:
        raise ValueError(f"hardware error status must be a byte 0..255, got {status!r}")
    names = []
    for bit in range(8):
        if status >> bit & 1:
            names.append(HARDWARE_ERROR_BITS.get(bit, f"bit{bit}"))
    return names


def to_signed(value: int, size: int) -> int:
    """Two's-complement interpretation of an unsigned ``size``-byte register value."""
    bits = 8 * size
    value &= (1 << bits) - 1
    return value - (1 << bits) if value >> (bits - 1) else value


def to_unsigned(value: int, size: int) -> int:
    """Unsigned ``size``-byte encoding of a (possibly negative) integer; ``ValueError`` if it won't fit."""
    bits = 8 * size
    lo, hi = -(1 << (bits - 1)), (1 << bits) - 1
    if not lo <= int(value) <= hi:
        raise ValueError(f"value {value} does not fit in {size} byte(s) [{lo}, {hi}]")
    return int(value) & ((1 << bits) - 1)
