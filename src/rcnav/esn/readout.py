"""Linear readout with bias trained by (ridge) least squares, and the winner-take-all output g.

Training solves eq. (3)-(4) of the paper, ``M W = Y`` with ``M = [states, 1]``, through the normal
equations ``(M^T M + ridge * D) W = M^T Y``, where ``D`` is the identity except for a 0 at the bias
entry (the bias is not regularised). ``M^T M`` and ``M^T Y`` are accumulated in float64 over any
number of chunks and sequences (`RidgeAccumulator`), so the stacked ``M`` never has to exist.

With ``ridge > 0`` the system is positive definite and solved by Cholesky. With ``ridge = 0``
(plain least squares, the paper's choice) it is solved by an eigen-decomposition pseudo-inverse,
which gives the minimum-norm least-squares solution ``pinv(M) Y`` also when ``M`` is rank
deficient; eigenvalues below ``rcond * max eigenvalue`` count as zero.
"""

from __future__ import annotations

import threading
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import scipy.linalg
from numpy.typing import ArrayLike

from rcnav.errors import ConfigError, FileFormatError
from rcnav.esn.resample import downsample, upsample
from rcnav.parallel import thread_map

__all__ = [
    "Readout",
    "RidgeAccumulator",
    "fit_readout",
    "winner_take_all",
    "group_argmax",
    "downsample",
    "upsample",
]

_CHUNK_ROWS = 8192
# rows copied at a time into a chunk's M (the kept rows' temporary stays small)
_BLOCK_ROWS = 512


class Readout:
    """Linear map y = W_out x + bias; W_out (n_outputs, n_features), bias (n_outputs,), float64."""

    def __init__(self, W_out: ArrayLike, bias: ArrayLike, ridge: float | None = None) -> None:
        """W_out (n_outputs, n_features), bias (n_outputs,); `ridge` records how it was trained."""
        W = np.array(W_out, dtype=np.float64)
        b = np.array(bias, dtype=np.float64)
        if W.ndim != 2:
            raise ConfigError(f"W_out must be 2-D (n_outputs, n_features), got shape {W.shape}")
        if b.shape != (W.shape[0],):
            raise ConfigError(f"bias must have shape ({W.shape[0]},), got {b.shape}")
        W.setflags(write=False)
        b.setflags(write=False)
        self.W_out = W
        self.bias = b
        self.ridge = None if ridge is None else float(ridge)
        self._cast: dict[np.dtype, tuple[np.ndarray, np.ndarray]] = {}

    @property
    def n_features(self) -> int:
        """Number of inputs (reservoir units)."""
        return self.W_out.shape[1]

    @property
    def n_outputs(self) -> int:
        """Number of outputs."""
        return self.W_out.shape[0]

    def predict(self, X: ArrayLike) -> np.ndarray:
        """(..., n_features) -> (..., n_outputs), in the dtype of X (float64 for integer X)."""
        X = np.asarray(X)
        if X.ndim == 0 or X.shape[-1] != self.n_features:
            raise ConfigError(
                f"readout expects (..., {self.n_features}) features, got shape {X.shape}"
            )
        if not np.issubdtype(X.dtype, np.floating):
            X = X.astype(np.float64)
        if X.dtype not in self._cast:
            self._cast[X.dtype] = (
                np.ascontiguousarray(self.W_out.T, dtype=X.dtype),
                self.bias.astype(X.dtype),
            )
        Wt, b = self._cast[X.dtype]
        out = X @ Wt
        out += b
        return out

    __call__ = predict

    def to_arrays(self, prefix: str = "") -> dict[str, np.ndarray]:
        """The arrays to store: {prefix + 'W_out', prefix + 'bias'}."""
        return {prefix + "W_out": self.W_out, prefix + "bias": self.bias}

    def to_meta(self) -> dict[str, Any]:
        """JSON-able description (shapes and ridge) checked again on load."""
        return {"n_features": self.n_features, "n_outputs": self.n_outputs, "ridge": self.ridge}

    @classmethod
    def from_arrays(
        cls,
        arrays: Mapping[str, np.ndarray],
        meta: Mapping[str, Any],
        prefix: str = "",
        source: str = "",
    ) -> Readout:
        """Rebuild from `to_arrays`/`to_meta` output; FileFormatError naming `source` and field."""
        where = f"{source}: " if source else ""
        try:
            n_features = int(meta["n_features"])
            n_outputs = int(meta["n_outputs"])
            ridge = meta.get("ridge")
            ridge = None if ridge is None else float(ridge)
        except (KeyError, TypeError, ValueError) as e:
            raise FileFormatError(f"{where}readout metadata is invalid ({e!r})") from None
        expected = {"W_out": (n_outputs, n_features), "bias": (n_outputs,)}
        for name, shape in expected.items():
            key = prefix + name
            if key not in arrays:
                raise FileFormatError(f"{where}missing array '{key}'")
            arr = arrays[key]
            if arr.shape != shape:
                raise FileFormatError(
                    f"{where}array '{key}' has shape {arr.shape}, expected {shape}"
                )
            if not np.issubdtype(arr.dtype, np.floating):
                raise FileFormatError(f"{where}array '{key}' has dtype {arr.dtype}, expected float")
        return cls(arrays[prefix + "W_out"], arrays[prefix + "bias"], ridge=ridge)

    def __repr__(self) -> str:
        return f"Readout(n_features={self.n_features}, n_outputs={self.n_outputs})"


class RidgeAccumulator:
    """Streams M^T W M and M^T W Y (M = [X, 1], W = sample weights) in float64; `solve` -> Readout.

    `mask` may be per sample (shape X.shape[:-1]) or per sample and output (X.shape[:-1] +
    (n_outputs,)); in the second case each output gets its own normal matrix, built once per
    distinct mask column. Boolean masks select samples, float masks are non-negative weights.
    Targets of excluded (mask False / weight 0) samples are never read, so they may be NaN.
    """

    def __init__(self, n_features: int, n_outputs: int, dtype: type = np.float64) -> None:
        """Empty accumulator for (n_features,) -> (n_outputs,); dtype of the sums (float64)."""
        for name, v in (("n_features", n_features), ("n_outputs", n_outputs)):
            if isinstance(v, bool) or not isinstance(v, int | np.integer) or v < 1:
                raise ConfigError(f"{name} must be an integer >= 1, got {v!r}")
        self.n_features = int(n_features)
        self.n_outputs = int(n_outputs)
        self.dtype = np.dtype(dtype)
        if self.dtype not in (np.float64, np.longdouble):
            raise ConfigError(f"dtype must be float64 (or longdouble), got {self.dtype}")
        p = self.n_features + 1
        self._A = np.zeros((p, p), self.dtype)  # becomes (n_outputs, p, p) on a per-output mask
        self._B = np.zeros((p, self.n_outputs), self.dtype)
        self._weight = np.zeros(self.n_outputs, self.dtype)
        self.n_rows = 0

    @property
    def per_output(self) -> bool:
        """True once a per-output mask made the outputs' normal matrices differ."""
        return self._A.ndim == 3

    @property
    def weight_sum(self) -> np.ndarray:
        """(n_outputs,) total sample weight (= sample count for boolean masks) per output."""
        return self._weight.copy()

    def add(
        self, X: ArrayLike, Y: ArrayLike, mask: ArrayLike | None = None, washout: int = 0
    ) -> None:
        """Add states X (T, n) or (B, T, n) with targets Y (..., n_outputs), after a washout.

        The first `washout` steps of each sequence in this call (axis -2) are skipped; for one long
        sequence fed in several calls, give the washout with the first chunk only.
        """
        X = np.asarray(X)
        Y = np.asarray(Y)
        n, m = self.n_features, self.n_outputs
        if X.ndim not in (2, 3) or X.shape[-1] != n:
            raise ConfigError(f"states must have shape (T, {n}) or (B, T, {n}), got {X.shape}")
        if Y.shape == X.shape[:-1] and m == 1:
            Y = Y[..., None]
        if Y.shape != X.shape[:-1] + (m,):
            raise ConfigError(
                f"targets must have shape {X.shape[:-1] + (m,)} to match states {X.shape}, "
                f"got {Y.shape}"
            )
        if isinstance(washout, bool) or not isinstance(washout, int | np.integer) or washout < 0:
            raise ConfigError(f"washout must be an integer >= 0, got {washout!r}")
        w = None
        if mask is not None:
            w = np.asarray(mask)
            if w.shape not in (X.shape[:-1], Y.shape):
                raise ConfigError(
                    f"mask must have shape {X.shape[:-1]} (per sample) or {Y.shape} "
                    f"(per sample and output), got {w.shape}"
                )
            if w.dtype != np.bool_:
                if not np.issubdtype(w.dtype, np.number):
                    raise ConfigError(f"mask must be boolean or numeric, got dtype {w.dtype}")
                w = w.astype(np.float64)
                if not np.all(np.isfinite(w)) or np.any(w < 0):
                    raise ConfigError("mask weights must be finite and >= 0")
            w = w[..., washout:, :] if w.shape == Y.shape else w[..., washout:]
        # (B, T, n): the rows are read chunk by chunk from here, never copied whole
        X = X[..., washout:, :]
        X = X[None] if X.ndim == 2 else X
        Y = Y[..., washout:, :]
        Y = Y.reshape(-1, m)
        rows = len(Y)
        if w is not None:
            w = w.reshape(rows, -1)
            if w.shape[1] > 1 and np.all(w == w[:, :1]):
                w = w[:, :1]
        # the chunks' sums on threads, added in chunk order: the same sums with any thread count;
        # each thread fills its chunks' M in a buffer of its own
        chunks = [slice(i, min(i + _CHUNK_ROWS, rows)) for i in range(0, rows, _CHUNK_ROWS)]
        scratch = threading.local()
        parts = thread_map(
            lambda sl: _chunk_sums(X, sl, Y[sl], None if w is None else w[sl], self.dtype, scratch),
            chunks,
        )
        for chunk in parts:
            if len(chunk) > 1 and not self.per_output:
                self._A = np.repeat(self._A[None], m, axis=0)
            for cols, MtM, MtY, weight in chunk:
                if self.per_output:
                    self._A[cols] += MtM
                else:
                    self._A += MtM
                self._B[:, cols] += MtY
                self._weight[cols] += weight
        self.n_rows += rows

    def solve(self, ridge: float = 0.0, rcond: float | None = None) -> Readout:
        """Readout minimising sum w |y - W_out x - bias|^2 + ridge |W_out|^2 (bias unpenalised).

        `rcond` (ridge 0 or singular systems): relative eigenvalue cutoff of the normal matrix,
        default (n_features + 1) * machine epsilon.
        """
        ridge = float(ridge)
        if not np.isfinite(ridge) or ridge < 0:
            raise ConfigError(f"ridge must be finite and >= 0, got {ridge!r}")
        if np.any(self._weight <= 0):
            raise ConfigError("no training samples (after washout and mask) for some output")
        p = self.n_features + 1
        if rcond is None:
            rcond = p * np.finfo(np.float64).eps
        if self.per_output:
            sol = np.empty((p, self.n_outputs))
            for k in range(self.n_outputs):
                sol[:, k : k + 1] = _solve_normal(self._A[k], self._B[:, k : k + 1], ridge, rcond)
        else:
            sol = _solve_normal(self._A, self._B, ridge, rcond)
        if not np.all(np.isfinite(sol)):
            raise ConfigError("readout solution is not finite (non-finite states or targets?)")
        return Readout(sol[:-1].T, sol[-1], ridge=ridge)


def _chunk_matrix(scratch: threading.local, shape: tuple[int, int], dtype: Any) -> np.ndarray:
    """A C-contiguous (rows, n + 1) array for a chunk's M, over this thread's buffer in `scratch`
    (an `add` call's), grown as needed."""
    size = shape[0] * shape[1]
    buf = getattr(scratch, "M", None)
    if buf is None or buf.size < size or buf.dtype != np.dtype(dtype):
        buf = scratch.M = np.empty(size, dtype)
    return buf[:size].reshape(shape)


def rows_into(X: np.ndarray, sl: slice, out: np.ndarray, keep: np.ndarray | None = None) -> None:
    """Rows sl of X (B, T, n) flattened to (B * T, n), those where keep (rows of sl,) is True if
    given, written in order into out (rows, n); in blocks of `_BLOCK_ROWS` rows, so that no
    temporary array is large."""
    T = X.shape[1]
    r, o = sl.start, 0
    while r < sl.stop:
        b, t = divmod(r, T)
        k = min(T - t, sl.stop - r, _BLOCK_ROWS)
        rows = X[b, t : t + k]
        if keep is not None:
            rows = rows[keep[r - sl.start : r - sl.start + k]]
        out[o : o + len(rows)] = rows
        o += len(rows)
        r += k


def _chunk_sums(
    X: np.ndarray,
    sl: slice,
    Y: np.ndarray,
    w: np.ndarray | None,
    dtype: np.dtype,
    scratch: threading.local,
) -> list[tuple[np.ndarray, np.ndarray, np.ndarray, float]]:
    """One chunk's (cols, M^T W M, M^T W Y[:, cols], weight sum) per distinct mask column.

    X (B, T, n) states whose flattened rows sl are the chunk; Y (N, m) and w (N, 1) or (N, m)
    sample weights or None: the chunk's; M = [X rows, 1], built in `scratch` (`_chunk_matrix`).
    """
    m = Y.shape[1]
    n = X.shape[-1]
    N = sl.stop - sl.start
    if w is None or w.shape[1] == 1:
        groups = [(np.arange(m), None if w is None else w[:, 0])]
    else:
        patterns, inverse = np.unique(w.T, axis=0, return_inverse=True)
        groups = [(np.flatnonzero(inverse.ravel() == g), p) for g, p in enumerate(patterns)]
    out = []
    for cols, wc in groups:
        Yc, keep = Y, None
        if wc is not None:
            keep = wc > 0
            if keep.all():
                keep = None
            else:
                Yc, wc = Yc[keep], wc[keep]
            if wc.dtype == np.bool_:
                wc = None
        rows = N if keep is None else int(keep.sum())
        M = _chunk_matrix(scratch, (rows, n + 1), dtype)
        rows_into(X, sl, M[:, :n], keep)
        M[:, n] = 1.0
        Yk = Yc[:, cols].astype(dtype)
        if wc is not None:
            s = np.sqrt(wc)
            M *= s[:, None]
            Yk *= s[:, None]
        out.append((cols, M.T @ M, M.T @ Yk, rows if wc is None else wc.sum()))
    return out


def _solve_normal(A: np.ndarray, B: np.ndarray, ridge: float, rcond: float) -> np.ndarray:
    """Solve (A + ridge D) W = B; A (p, p) symmetric PSD, B (p, m), D = I but 0 at the bias."""
    A = np.array(A, dtype=np.float64)
    B = np.asarray(B, dtype=np.float64)
    if ridge > 0:
        idx = np.arange(A.shape[0] - 1)
        A[idx, idx] += ridge
        try:
            return scipy.linalg.cho_solve(scipy.linalg.cho_factor(A), B)
        except np.linalg.LinAlgError:
            pass
    evals, V = scipy.linalg.eigh(A)
    keep = evals > rcond * max(evals[-1], 0.0)
    V = V[:, keep]
    return V @ ((V.T @ B) / evals[keep, None])


def _as_list(a: Any) -> list[Any] | None:
    if a is None:
        return None
    if isinstance(a, list | tuple):
        return list(a)
    return [a]


def fit_readout(
    states: ArrayLike | Sequence[ArrayLike],
    targets: ArrayLike | Sequence[ArrayLike],
    ridge: float = 0.0,
    washout: int = 0,
    mask: ArrayLike | Sequence[ArrayLike] | None = None,
) -> Readout:
    """Fit on states (T, n) / (B, T, n), or a list of such arrays (sequences of any length).

    targets (..., n_outputs) and mask (per sample or per sample and output) follow the same
    layout; `washout` steps are skipped at the start of every sequence.
    """
    S = _as_list(states)
    Yl = _as_list(targets)
    masks = _as_list(mask)
    if not S:
        raise ConfigError("no states given")
    if len(Yl) != len(S) or (masks is not None and len(masks) != len(S)):
        raise ConfigError("states, targets and mask must have the same number of sequences")
    first_X, first_Y = np.asarray(S[0]), np.asarray(Yl[0])
    n_outputs = 1 if first_Y.ndim == first_X.ndim - 1 else first_Y.shape[-1]
    acc = RidgeAccumulator(first_X.shape[-1], n_outputs)
    for i, (X, Y) in enumerate(zip(S, Yl, strict=True)):
        acc.add(X, Y, mask=None if masks is None else masks[i], washout=washout)
    return acc.solve(ridge)


def _check_groups(Y: np.ndarray, groups: Sequence[int]) -> np.ndarray:
    sizes = np.asarray(tuple(groups), dtype=np.int64)
    if sizes.ndim != 1 or sizes.size == 0 or np.any(sizes < 1):
        raise ConfigError(f"groups must be a non-empty sequence of sizes >= 1, got {groups!r}")
    if Y.ndim == 0 or sizes.sum() != Y.shape[-1]:
        raise ConfigError(
            f"group sizes {tuple(sizes.tolist())} sum to {sizes.sum()}, but outputs have shape "
            f"{Y.shape}"
        )
    return sizes


def group_argmax(Y: ArrayLike, groups: Sequence[int]) -> np.ndarray:
    """(..., sum(groups)) -> (..., len(groups)) int: index of the largest output in each group."""
    Y = np.asarray(Y)
    sizes = _check_groups(Y, groups)
    starts = np.concatenate(([0], np.cumsum(sizes)[:-1]))
    out = np.empty(Y.shape[:-1] + (len(sizes),), dtype=np.intp)
    for g, (s, k) in enumerate(zip(starts, sizes, strict=True)):
        out[..., g] = np.argmax(Y[..., s : s + k], axis=-1)
    return out


def winner_take_all(Y: ArrayLike, groups: Sequence[int]) -> np.ndarray:
    """g(Y): (..., sum(groups)) -> same shape; +1 at each group's largest output, -1 elsewhere.

    Ties go to the first maximum, so each group has exactly one +1. Float dtype of Y is kept.
    """
    Y = np.asarray(Y)
    sizes = _check_groups(Y, groups)
    dtype = Y.dtype if np.issubdtype(Y.dtype, np.floating) else np.float64
    out = np.full(Y.shape, -1.0, dtype=dtype)
    starts = np.concatenate(([0], np.cumsum(sizes)[:-1]))
    idx = group_argmax(Y, groups) + starts
    np.put_along_axis(out, idx, 1.0, axis=-1)
    return out
