"""Down- and up-sampling of sequences along the time axis.

The time axis is ``axis=-2`` by default, the layout of ``(T, n)`` and ``(B, T, n)`` arrays; pass
``axis`` explicitly for other layouts (``axis=0`` for ``(T,)``, ``axis=-1`` for ``(B, T)`` labels).

``downsample(X, d)`` keeps ``T // d`` complete blocks of ``d`` samples and drops an incomplete
last block. Block ``k`` covers full-rate samples ``k*d ... k*d + d - 1``; ``"decimate"`` keeps the
last of them (``X[k*d + d - 1]``, the latest input; a view of ``X``), ``"average"`` their mean.

``upsample(Y, d)`` holds each sample for ``d`` full-rate steps: full-rate sample ``t`` gets
``Y[t // d]``. Note for pairing with ``"decimate"``: ``Y[k]`` was computed from data up to full-rate
step ``k*d + d - 1``, so holding it over ``k*d ... k*d + d - 1`` looks ahead by up to ``d - 1``
steps; a strictly causal pairing delays the held signal by ``d - 1`` steps.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from numpy.typing import ArrayLike

from rcnav.errors import ConfigError

DOWNSAMPLE_METHODS = ("decimate", "average")


def _check_factor(factor: int) -> int:
    if isinstance(factor, bool) or not isinstance(factor, int | np.integer) or factor < 1:
        raise ConfigError(f"factor must be an integer >= 1, got {factor!r}")
    return int(factor)


def _time_axis(X: np.ndarray, axis: int) -> int:
    if not -X.ndim <= axis < X.ndim:
        raise ConfigError(
            f"time axis {axis} does not exist for an array of shape {X.shape}; "
            "pass axis=0 for a (T,) array"
        )
    return axis % X.ndim


def downsample(
    X: ArrayLike,
    factor: int,
    method: Literal["decimate", "average"] = "decimate",
    axis: int = -2,
) -> np.ndarray:
    """(..., T, n) -> (..., T // factor, n): per block the last sample, or the mean ("average")."""
    factor = _check_factor(factor)
    if method not in DOWNSAMPLE_METHODS:
        raise ConfigError(f"method must be one of {DOWNSAMPLE_METHODS}, got {method!r}")
    X = np.asarray(X)
    ax = _time_axis(X, axis)
    n_blocks = X.shape[ax] // factor
    if method == "decimate":  # a view: samples factor - 1, 2 factor - 1, ... of the blocks
        return X[(slice(None),) * ax + (slice(factor - 1, n_blocks * factor, factor),)]
    kept = np.take(X, np.arange(n_blocks * factor), axis=ax)
    blocks = kept.reshape(X.shape[:ax] + (n_blocks, factor) + X.shape[ax + 1 :])
    dtype = X.dtype if np.issubdtype(X.dtype, np.inexact) else np.float64
    return blocks.mean(axis=ax + 1, dtype=dtype)


def upsample(Y: ArrayLike, factor: int, length: int | None = None, axis: int = -2) -> np.ndarray:
    """(..., T, n) -> (..., T * factor or length, n): hold each sample for `factor` steps.

    With `length`, the result is cut to `length` samples, or extended by holding the last sample.
    """
    factor = _check_factor(factor)
    Y = np.asarray(Y)
    ax = _time_axis(Y, axis)
    out = np.repeat(Y, factor, axis=ax)
    if length is None:
        return out
    if isinstance(length, bool) or not isinstance(length, int | np.integer) or length < 0:
        raise ConfigError(f"length must be an integer >= 0, got {length!r}")
    n = out.shape[ax]
    if length <= n:
        return np.take(out, np.arange(length), axis=ax)
    if n == 0:
        raise ConfigError(f"cannot extend an empty sequence to length {length}")
    idx = np.minimum(np.arange(length), n - 1)
    return np.take(out, idx, axis=ax)
