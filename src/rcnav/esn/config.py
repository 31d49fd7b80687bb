"""A reservoir's parameters (`ReservoirConfig`), its leak forms and weight dtypes."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from rcnav.errors import ConfigError

LEAK_FORMS = ("paper", "standard")
DTYPES = {"float64": np.float64, "float32": np.float32}


def _is_int(v: Any) -> bool:
    return isinstance(v, int | np.integer) and not isinstance(v, bool)


def _is_real(v: Any) -> bool:
    return isinstance(v, int | float | np.integer | np.floating) and not isinstance(v, bool)


@dataclass(frozen=True)
class ReservoirConfig:
    """Every parameter of a reservoir; validated on construction (ConfigError naming the field).

    n_inputs, n_units >= 1; leak_rate in (0, 1]; spectral_radius >= 0 (default 0.98, the paper's);
    input_density in [0, 1] (default 0.3); input_scaling a number or one per input (a list or
    array becomes a tuple); bias_scaling >= 0 (default 0.2: the paper gives no value, a prototype
    found 0.2 better than 0.5 for navigation); leak_form "paper" or "standard"; seed >= 0;
    dtype "float64" or "float32"; connectivity in (0, 1], the fraction of non-zero entries of W
    (default 1: dense, the paper's).

    Table I: localization n_inputs 8, n_units 400, leak_rate 0.01, input_density 0.3; navigation
    n_inputs 19, n_units 400, leak_rate 1, input_density 0.5.
    """

    n_inputs: int
    n_units: int = 400
    leak_rate: float = 1.0
    spectral_radius: float = 0.98
    input_density: float = 0.3
    input_scaling: float | tuple[float, ...] = 1.0
    bias_scaling: float = 0.2
    leak_form: str = "paper"
    seed: int = 0
    dtype: str = "float64"
    connectivity: float = 1.0

    def __post_init__(self) -> None:
        for name in ("n_inputs", "n_units"):
            v = getattr(self, name)
            if not _is_int(v) or v < 1:
                raise ConfigError(f"{name} must be an integer >= 1, got {v!r}")
            object.__setattr__(self, name, int(v))
        for name in (
            "leak_rate",
            "spectral_radius",
            "input_density",
            "bias_scaling",
            "connectivity",
        ):
            v = getattr(self, name)
            if not _is_real(v) or not math.isfinite(v):
                raise ConfigError(f"{name} must be a finite number, got {v!r}")
            object.__setattr__(self, name, float(v))
        if not 0.0 < self.leak_rate <= 1.0:
            raise ConfigError(f"leak_rate must be in (0, 1], got {self.leak_rate!r}")
        if self.spectral_radius < 0:
            raise ConfigError(f"spectral_radius must be >= 0, got {self.spectral_radius!r}")
        if not 0.0 <= self.input_density <= 1.0:
            raise ConfigError(f"input_density must be in [0, 1], got {self.input_density!r}")
        if self.bias_scaling < 0:
            raise ConfigError(f"bias_scaling must be >= 0, got {self.bias_scaling!r}")
        if not 0.0 < self.connectivity <= 1.0:
            raise ConfigError(f"connectivity must be in (0, 1], got {self.connectivity!r}")
        s = self.input_scaling
        if _is_real(s):
            if not math.isfinite(s):
                raise ConfigError(f"input_scaling must be finite, got {s!r}")
            object.__setattr__(self, "input_scaling", float(s))
        else:
            try:
                vec = tuple(float(v) for v in np.asarray(s, dtype=np.float64).ravel())
                ok = np.ndim(s) == 1
            except (TypeError, ValueError):
                ok = False
            if not ok or len(vec) != self.n_inputs or not all(map(math.isfinite, vec)):
                raise ConfigError(
                    f"input_scaling must be a finite number or a vector of length "
                    f"n_inputs={self.n_inputs}, got {s!r}"
                )
            object.__setattr__(self, "input_scaling", vec)
        if self.leak_form not in LEAK_FORMS:
            raise ConfigError(f"leak_form must be one of {LEAK_FORMS}, got {self.leak_form!r}")
        if self.dtype not in DTYPES:
            raise ConfigError(f"dtype must be one of {tuple(DTYPES)}, got {self.dtype!r}")
        if not _is_int(self.seed) or self.seed < 0:
            raise ConfigError(f"seed must be an integer >= 0, got {self.seed!r}")
        object.__setattr__(self, "seed", int(self.seed))

    def to_dict(self) -> dict[str, Any]:
        """JSON-able dict (dataclasses.asdict; a vector input_scaling becomes a list)."""
        d = dataclasses.asdict(self)
        if isinstance(d["input_scaling"], tuple):
            d["input_scaling"] = list(d["input_scaling"])
        return d

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> ReservoirConfig:
        """Inverse of `to_dict`; ConfigError on unknown or missing fields."""
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(d) - names)
        if unknown:
            raise ConfigError(f"unknown reservoir config field(s): {', '.join(unknown)}")
        if "n_inputs" not in d:
            raise ConfigError("reservoir config field 'n_inputs' is missing")
        return cls(**d)


__all__ = ["DTYPES", "LEAK_FORMS", "ReservoirConfig"]
