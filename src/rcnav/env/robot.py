"""The e-puck-like robot: body and wheel geometry, and its 8 long-range IR sensors' response."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from rcnav.errors import ConfigError

#: e-puck proximity sensor directions ps0..ps7 in degrees from the heading (left positive).
EPUCK_SENSOR_ANGLES = (-17.0, -46.0, -90.0, -151.0, 151.0, 90.0, 46.0, 17.0)


def _sharp_table() -> tuple[tuple[float, float, float], ...]:
    """Normalised long-range IR lookup table rows (distance cm, response, relative noise sd).

    The response follows a Sharp ranger's ~1/d output, rescaled so that 5 cm -> 1 and 80 cm -> 0:
    r(d) = (1/d - 1/80) / (1/5 - 1/80); 3 % relative Gaussian noise.
    """
    ds = (5.0, 6.0, 7.0, 8.0, 10.0, 12.0, 15.0, 20.0, 25.0, 30.0, 40.0, 50.0, 60.0, 70.0, 80.0)
    rows = [(0.0, 1.0, 0.03)]
    rows += [(d, (1.0 / d - 1.0 / 80.0) / (1.0 / 5.0 - 1.0 / 80.0), 0.03) for d in ds]
    return tuple(rows)


@dataclass(frozen=True)
class RobotParams:
    """Differential-drive body of the paper's e-puck (lengths cm, speeds steps/s, time s)."""

    radius: float = 5.0
    wheel_radius: float = 2.0
    axle: float = 5.3
    max_speed: float = 300.0
    steps_per_rev: int = 1000
    dt: float = 0.032

    def __post_init__(self) -> None:
        for name in ("radius", "wheel_radius", "axle", "max_speed", "dt"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
                raise ConfigError(f"RobotParams.{name}: must be a positive number, got {v!r}")
        if not (isinstance(self.steps_per_rev, int) and self.steps_per_rev > 0):
            raise ConfigError(
                f"RobotParams.steps_per_rev: must be a positive integer, got {self.steps_per_rev!r}"
            )

    @property
    def cm_per_step(self) -> float:
        """Wheel rim travel per motor step (cm)."""
        return 2.0 * math.pi * self.wheel_radius / self.steps_per_rev

    @property
    def max_cm_s(self) -> float:
        """Top wheel speed in cm/s (3.77 for the paper's robot)."""
        return self.max_speed * self.cm_per_step


@dataclass(frozen=True)
class SensorParams:
    """The 8 IR distance sensors: directions, range, sub-rays, response table and noise.

    Distances are measured from the body edge along each sensor's direction. `table` rows are
    (distance, response, relative noise sd) as in a Webots lookupTable: the response is linearly
    interpolated and Gaussian noise of sd = response * relative sd is added, then clipped to [0, 1].
    With `n_rays` > 1 the responses of rays spread evenly over `aperture_deg` are averaged. The
    last four fields are test-time faults (sensors by index, 0..7 for ps0..ps7; one fault each).
    """

    angles_deg: tuple[float, ...] = EPUCK_SENSOR_ANGLES
    min_range: float = 5.0
    max_range: float = 80.0
    n_rays: int = 3
    aperture_deg: float = 10.0
    noise: bool = True
    table: tuple[tuple[float, float, float], ...] = field(default_factory=_sharp_table)
    relative_noise: float | None = None
    """Relative sd of every reading's noise (0.03 = 3 %), in place of the table's; None: the
    table's (3 %)."""
    dead: tuple[int, ...] = ()
    """Dead sensors: they read 0."""
    stuck: tuple[tuple[int, float], ...] = ()
    """(sensor, value) pairs: the sensor reads this value in [0, 1], whatever it faces."""
    offset: tuple[tuple[int, float], ...] = ()
    """(sensor, offset) pairs: the offset is added to the sensor's noisy reading, then clipped to
    [0, 1]."""

    def __post_init__(self) -> None:
        if len(self.angles_deg) < 1:
            raise ConfigError("SensorParams.angles_deg: need at least one sensor")
        if not (0 <= self.min_range < self.max_range):
            raise ConfigError(
                f"SensorParams.min_range/max_range: need 0 <= min < max, got "
                f"{self.min_range}, {self.max_range}"
            )
        if not (isinstance(self.n_rays, int) and self.n_rays >= 1):
            raise ConfigError(f"SensorParams.n_rays: must be an integer >= 1, got {self.n_rays!r}")
        if not (0 <= self.aperture_deg < 180):
            raise ConfigError(
                f"SensorParams.aperture_deg: must be in [0, 180), got {self.aperture_deg}"
            )
        t = np.asarray(self.table, dtype=float)
        if t.ndim != 2 or t.shape[1] != 3 or len(t) < 2:
            raise ConfigError("SensorParams.table: expected rows of (distance, response, noise)")
        if np.any(np.diff(t[:, 0]) <= 0):
            raise ConfigError("SensorParams.table: distances must increase")
        if np.any((t[:, 1] < 0) | (t[:, 1] > 1)) or np.any(t[:, 2] < 0):
            raise ConfigError("SensorParams.table: responses in [0, 1], noise >= 0")
        rel = self.relative_noise
        if rel is not None and not (
            isinstance(rel, int | float) and not isinstance(rel, bool) and 0 <= rel < math.inf
        ):
            raise ConfigError(f"SensorParams.relative_noise: must be >= 0 or None, got {rel!r}")
        self.fault_array()

    def fault_array(self) -> np.ndarray:
        """Each sensor's fault as (n_sensors, 2) rows [kind, value]: kind 0 none, 1 dead,
        2 stuck at value, 3 offset by value; ConfigError for a bad or doubled fault."""
        out = np.zeros((self.n_sensors, 2))
        faults = [("dead", (i, 0.0), 1) for i in self.dead]
        faults += [("stuck", p, 2) for p in self.stuck] + [("offset", p, 3) for p in self.offset]
        for name, pair, kind in faults:
            try:
                i, v = pair
            except (TypeError, ValueError):
                raise ConfigError(
                    f"SensorParams.{name}: expected (sensor, value), got {pair!r}"
                ) from None
            if isinstance(i, bool) or not isinstance(i, int) or not 0 <= i < self.n_sensors:
                raise ConfigError(
                    f"SensorParams.{name}: sensor {i!r} is not 0..{self.n_sensors - 1}"
                )
            lo = -1.0 if kind == 3 else 0.0
            if isinstance(v, bool) or not isinstance(v, int | float) or not lo <= v <= 1:
                raise ConfigError(f"SensorParams.{name}: sensor {i}: {v!r} is not in [{lo:g}, 1]")
            if out[i, 0] != 0:
                raise ConfigError(f"SensorParams.{name}: sensor {i} has a fault already")
            out[i] = kind, v
        return out

    @property
    def faulty(self) -> bool:
        """Whether any sensor has a fault."""
        return bool(self.dead or self.stuck or self.offset)

    @property
    def n_sensors(self) -> int:
        """Number of sensors (8)."""
        return len(self.angles_deg)

    def ray_angles(self) -> np.ndarray:
        """Angle of every sub-ray relative to the heading (rad), (n_sensors, n_rays)."""
        base = np.deg2rad(np.asarray(self.angles_deg, dtype=np.float64))
        if self.n_rays == 1:
            offs = np.zeros(1)
        else:
            half = np.deg2rad(self.aperture_deg) / 2
            offs = np.linspace(-half, half, self.n_rays)
        return np.ascontiguousarray(base[:, None] + offs[None, :])

    def table_array(self) -> np.ndarray:
        """The lookup table as a float64 array (rows, 3), `relative_noise` in its last column."""
        t = np.ascontiguousarray(np.asarray(self.table, dtype=np.float64))
        if self.relative_noise is not None:
            t[:, 2] = self.relative_noise
        return t

    def response(self, distance: np.ndarray) -> np.ndarray:
        """Noise-free normalised reading for distances from the body edge (cm), any shape."""
        t = self.table_array()
        d = np.minimum(np.asarray(distance, dtype=np.float64), self.max_range)
        return np.interp(d, t[:, 0], t[:, 1])
