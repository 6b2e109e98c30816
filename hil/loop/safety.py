"""Safety logic of the loop: limits, sample checks, stop reasons and the stop ramp.

Pure logic with no I/O; the executive calls it every step. What it enforces
(limits from the bench file's ``limits:`` section):

* DAC limits ``[dac_min_v, dac_max_v]`` and a slew limit ``slew_v_per_s``;
* sensor range ``[sensor_min_v, sensor_max_v]``: a reading outside stops the run;
* frozen sensor: the box's SENSOR_FROZEN status bit, or the same ADC code for
  ``FROZEN_STEPS`` steps while the command moved by more than ``FROZEN_DU_V``;
* missing or late samples: the last output is held; ``max_missing_in_row`` in a
  row stops the run;
* heartbeat loss (the box's ``health().alive``), checked every few steps;
* every stop ramps the output from where it is to ``safe_v`` at ``ramp_v_per_s``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum

from drivers.codec import Status
from hil.log.schema import LoopFlags
from hil.loop.bench import Limits

#: ADC code unchanged for this many steps while the command moves: frozen sensor
FROZEN_STEPS = 400
#: ... by more than this many volts
FROZEN_DU_V = 0.5
#: box status bit of a frozen sensor (the DBC's SensorFrozen, drivers.codec.Status)
STATUS_SENSOR_FROZEN = int(Status.SENSOR_FROZEN)


class StopReason(Enum):
    """Why a run ended, with the process exit code ``hil run`` returns."""

    COMPLETED = ("completed", 0)
    INTERRUPTED = ("interrupted", 130)      # SIGINT, as a shell reports it
    TERMINATED = ("terminated", 143)        # SIGTERM
    MISSING_SAMPLES = ("missing_samples", 20)
    HEARTBEAT_LOST = ("heartbeat_lost", 21)
    SENSOR_RANGE = ("sensor_range", 22)
    SENSOR_FROZEN = ("sensor_frozen", 23)
    OVERRUNS = ("overruns", 24)
    BOX_ERROR = ("box_error", 25)
    BOX_UNREACHABLE = ("box_unreachable", 3)  # the box could not be opened: nothing ran
    CONTROL_FAULT = ("control_fault", 26)   # non-finite command

    @property
    def text(self) -> str:
        """The name written to the log (``hil.result.stop_reason``)."""
        return self.value[0]

    @property
    def exit_code(self) -> int:
        """Process exit code."""
        return self.value[1]


MESSAGES: dict[StopReason, str] = {
    StopReason.COMPLETED: "run completed",
    StopReason.INTERRUPTED: "interrupted (SIGINT)",
    StopReason.TERMINATED: "terminated (SIGTERM)",
    StopReason.MISSING_SAMPLES: "too many missing or late samples in a row",
    StopReason.HEARTBEAT_LOST: "the box's heartbeat was lost",
    StopReason.SENSOR_RANGE: "sensor reading outside its allowed range",
    StopReason.SENSOR_FROZEN: "the sensor is frozen",
    StopReason.OVERRUNS: "too many real-time overruns in a row",
    StopReason.BOX_ERROR: "the box failed",
    StopReason.BOX_UNREACHABLE: "the box could not be opened; nothing ran",
    StopReason.CONTROL_FAULT: "the controller produced a non-finite command",
}


class Limiter:
    """DAC limits and slew limit on the command, one step at a time."""

    def __init__(self, limits: Limits, ts_s: float, u0: float) -> None:
        self.lo = limits.dac_min_v
        self.hi = limits.dac_max_v
        self.du = limits.slew_v_per_s * ts_s
        self.last = float(u0)

    def __call__(self, u: float) -> tuple[float, int]:
        """Limited command and the LoopFlags it raised."""
        flags = 0
        if u > self.hi:
            u, flags = self.hi, LoopFlags.DAC_SATURATED
        elif u < self.lo:
            u, flags = self.lo, LoopFlags.DAC_SATURATED
        d = u - self.last
        if d > self.du:
            u, flags = self.last + self.du, flags | LoopFlags.SLEW_LIMITED
        elif d < -self.du:
            u, flags = self.last - self.du, flags | LoopFlags.SLEW_LIMITED
        self.last = u
        return u, int(flags)


@dataclass
class SampleGuard:
    """Counts missing samples and watches the sensor; returns a stop reason or None."""

    limits: Limits
    missing_in_row: int = 0
    missing_total: int = 0
    late_total: int = 0
    _code: int = -1
    _same: int = 0
    _u_at_change: float = 0.0

    def missing(self, late: bool) -> StopReason | None:
        """A step without a usable sample (none came, or it answered an older step)."""
        self.missing_in_row += 1
        self.missing_total += 1
        if late:
            self.late_total += 1
        if self.missing_in_row >= self.limits.max_missing_in_row:
            return StopReason.MISSING_SAMPLES
        return None

    def sample(self, y: float, code: int, status: int, u: float) -> StopReason | None:
        """A good sample ``y`` (sensor V, ADC ``code``) with the box's ``status``."""
        self.missing_in_row = 0
        if not self.limits.sensor_min_v <= y <= self.limits.sensor_max_v or not math.isfinite(y):
            return StopReason.SENSOR_RANGE
        if status & STATUS_SENSOR_FROZEN:
            return StopReason.SENSOR_FROZEN
        if code != self._code:
            self._code, self._same, self._u_at_change = code, 0, u
            return None
        self._same += 1
        if self._same >= FROZEN_STEPS and abs(u - self._u_at_change) > FROZEN_DU_V:
            return StopReason.SENSOR_FROZEN
        return None


def stop_ramp(u_from: float, safe_v: float, ramp_v_per_s: float, ts_s: float) -> list[float]:
    """Commands, one per step, from ``u_from`` to ``safe_v`` at ``ramp_v_per_s``; ends at safe."""
    du = ramp_v_per_s * ts_s
    n = math.ceil(abs(safe_v - u_from) / du) if du > 0 else 0
    out = [u_from + (safe_v - u_from) * (i + 1) / n for i in range(n)] if n else []
    out.append(safe_v)
    return out
