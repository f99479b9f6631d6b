"""Command-line error handling shared by the hardware scripts (imports nothing that needs the SDK).

Every config, port or argument error of ``run_hardware.py``, ``setup_motors.py``, ``play_plan.py`` and
``emulator.py`` ends as one line on stderr naming the bad value and what is accepted, exit status 2,
no traceback; a missing ``hardware`` extra names the install command.
"""

from __future__ import annotations

import argparse
import sys
from typing import NoReturn

#: what installs the hardware backend's dependencies (dynamixel-sdk, pyserial)
HARDWARE_EXTRA = 'pip install -e ".[hardware]"'
_HARDWARE_MODULES = ("dynamixel_sdk", "serial")


class OneLineParser(argparse.ArgumentParser):
    """An ``ArgumentParser`` whose errors are one line (``prog: error: ... (see --help)``), exit 2."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message} (see --help)\n")


def fail(prog: str, message: object) -> int:
    """Print ``prog: error: message`` (one line) to stderr; return the exit status 2."""
    text = " ".join(str(message).split())
    print(f"{prog}: error: {text}", file=sys.stderr)
    return 2


def missing_hardware_extra(prog: str, err: ModuleNotFoundError) -> int:
    """The one-line error for a missing ``dynamixel_sdk``/``pyserial``; re-raises any other missing module."""
    name = (err.name or "").split(".")[0]
    if name not in _HARDWARE_MODULES:
        raise err
    return fail(
        prog,
        f"the hardware backend needs dynamixel-sdk and pyserial ({name} is not installed): {HARDWARE_EXTRA}",
    )


__all__ = ["HARDWARE_EXTRA", "OneLineParser", "fail", "missing_hardware_extra"]
