"""The backend's CSV log: one row per loop cycle (:data:`LOG_COLUMNS`) and one per event."""

from __future__ import annotations

import csv
from pathlib import Path
from typing import IO, Any

import numpy as np

LOG_COLUMNS = (
    ["t", "t_cycle", "step", "cycle"]
    + [f"u_{k}" for k in range(3)]
    + [f"v_cmd_{k}" for k in range(3)]
    + [f"goal_units_{k}" for k in range(3)]
    + [f"q_{k}" for k in range(3)]
    + [f"qd_{k}" for k in range(3)]
    + [f"load_{k}" for k in range(3)]
    + [f"ticks_{k}" for k in range(3)]
    + ["write_s", "read_s", "lateness_s", "retries", "event"]
)


class CycleLog:
    """A CSV file with the :data:`LOG_COLUMNS` header, or nothing (``path`` None)."""

    def __init__(self, path: Path | None) -> None:
        self._file: IO[str] | None = None
        self._writer: Any = None
        if path is not None:
            path.parent.mkdir(parents=True, exist_ok=True)
            self._file = open(path, "w", newline="")  # noqa: SIM115 - closed in close()
            self._writer = csv.writer(self._file)
            self._writer.writerow(LOG_COLUMNS)

    def cycle(
        self,
        t: float,
        t_cycle: float,
        step: int,
        cycle: int,
        u: np.ndarray,
        v: np.ndarray,
        units: np.ndarray,
        x: np.ndarray,
        loads: np.ndarray,
        ticks: np.ndarray,
        timing: tuple[float, float, float],
        retries: int,
        event: str,
    ) -> None:
        """One cycle: times (s since open), step and cycle index, input u (3,), commanded speeds v (3,),
        Goal Velocity units (3,), measured state x (6,), loads (3,), ticks (3,), (write, read,
        lateness) s, retries, event."""
        if self._writer is None:
            return
        self._writer.writerow(
            [
                f"{t:.6f}",
                f"{t_cycle:.6f}",
                step,
                cycle,
                *(f"{a:.6g}" for a in u),
                *(f"{a:.6g}" for a in v),
                *units.tolist(),
                *(f"{a:.7g}" for a in x),
                *(f"{a:.4f}" for a in loads),
                *(f"{a:.0f}" for a in ticks),
                *(f"{a:.6f}" for a in timing),
                retries,
                event,
            ]
        )

    def event(self, t: float, step: int, text: str) -> None:
        """An event row at time ``t`` (s since open): only ``t``, ``step``, cycle -1 and the text."""
        if self._writer is not None:
            self._writer.writerow([f"{t:.6f}", "", step, -1, *[""] * (len(LOG_COLUMNS) - 5), text])

    def flush(self) -> None:
        if self._file is not None:
            self._file.flush()

    def close(self) -> None:
        """Flush and close the file; never raises."""
        if self._file is not None:
            try:
                self._file.flush()
                self._file.close()
            except Exception:  # noqa: BLE001
                pass
            self._file = None
            self._writer = None
