"""Echo state network reservoir (Antonelo & Schrauwen, Section II-A) and ESN persistence.

Two leaky-integrator forms are available (``ReservoirConfig.leak_form``), with leak rate ``a``,
input ``u(t)``, state ``x(t)`` (``x(0) = 0``) and bias ``b``:

- ``"paper"``, eq. (1) exactly as printed (tanh outside the leak)::

      x(t+1) = tanh((1 - a) x(t) + a (W_in u(t) + W x(t) + b))

- ``"standard"`` (reservoirpy, Oger)::

      x(t+1) = (1 - a) x(t) + a tanh(W_in u(t) + W x(t) + b)

Both are the plain ESN ``x(t+1) = tanh(W_in u(t) + W x(t) + b)`` when ``a = 1``. ``run(U)[t]`` is
``x(t+1)``, the state after consuming ``u(t)``. The "paper" form is computed as
``tanh(W' x + a W_in u + a b)`` with ``W' = a W + (1 - a) I`` (same equation, one matmul a step).

Weights: ``W_in`` (n_units, n_inputs) has elements +1, -1, 0 with probabilities density/2,
density/2, 1 - density, multiplied column-wise by ``input_scaling``; ``W`` (n_units, n_units) is
dense N(0, 1) rescaled so that its largest absolute eigenvalue (``numpy.linalg.eigvals``) is
``spectral_radius``; ``bias`` (n_units,) is uniform in [-1, 1] times ``bias_scaling``. The three
are drawn in float64 from independent children (``Generator.spawn``) of
``numpy.random.default_rng(seed)``, in that order, then cast to ``dtype``; so ``W`` depends only on
(seed, n_units, spectral_radius, connectivity), and float32 weights are the float64 ones rounded.
With ``connectivity`` c < 1 (not in the paper), each N(0, 1) entry is kept with probability c (a
uniform draw from W's stream after the Gaussian ones) before the rescaling: a sparse W whose
non-zero entries are the dense draw's, scaled by one factor.

A block-diagonal ``W`` of equal blocks (reservoirs side by side, as ``HierarchyConfig.nav_members``
builds them) is run block by block, with 1 / K of the products of the dense matrix; a ``W'`` with
at most 15 % non-zero entries (a sparse W, stacked or not) is run as a compressed sparse row matrix
(a numba kernel, the sum over each row's non-zeros in column order). Both are found from the
weights, so a saved and loaded reservoir runs the same way.
Persistence stores the weight arrays themselves and loads them as they are (no regeneration), so a
saved model does not depend on numpy's random streams; shapes and dtype are checked against the
stored config. Bundles of named modules (`save_modules`, `load_modules`) are
`rcnav.esn.persistence`, and `ReservoirConfig` is `rcnav.esn.config`, both re-exported here.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numba
import numpy as np
from numpy.typing import ArrayLike

from rcnav.errors import ConfigError, FileFormatError
from rcnav.esn.config import DTYPES, LEAK_FORMS, ReservoirConfig
from rcnav.esn.persistence import (
    ESN_FORMAT_VERSION,
    ESN_KIND,
    ESN_LEGACY_VERSIONS,
    load_modules,
    save_modules,
)
from rcnav.parallel import one_blas_thread, thread_map

# `run` splits a batch into halves of >= 8 sequences from this much work (B T N^2) on
_THREAD_WORK = 50_000_000
_MIN_HALF = 8
# W' with at most this fraction of non-zero entries is run as a sparse matrix (`_sparse_product`),
# below which the sparse product is the faster (benchmarks/sparse.py, docs/benchmarks.md)
_SPARSE_BELOW = 0.15


@numba.njit(cache=True, nogil=True)
def _leak_into(x: np.ndarray, h: np.ndarray, a: float, out: np.ndarray) -> None:
    """out = (1 - a) x + a h on (B, N) arrays, in one call and without temporaries."""
    B, N = x.shape
    for b in range(B):
        for i in range(N):
            out[b, i] = x[b, i] + a * (h[b, i] - x[b, i])


@numba.njit(cache=True, nogil=True)
def _sparse_product(
    indptr: np.ndarray, indices: np.ndarray, data: np.ndarray, x: np.ndarray, out: np.ndarray
) -> None:
    """out = x @ W'.T for W' (N, N) in CSR form (indptr, indices, data), x and out (B, N)."""
    B, N = x.shape
    xt = np.empty((N, B), x.dtype)  # one state per column: the B products of a weight together
    for j in range(N):
        for b in range(B):
            xt[j, b] = x[b, j]
    acc = np.empty(B, x.dtype)
    for i in range(N):
        acc[:] = 0
        for k in range(indptr[i], indptr[i + 1]):
            w = data[k]
            j = indices[k]
            for b in range(B):
                acc[b] += w * xt[j, b]
        for b in range(B):
            out[b, i] = acc[b]


class Reservoir:
    """Fixed random reservoir; `run` for whole sequences (batched), `step` for closed loop.

    Build with a config or with its fields as keywords: ``Reservoir(cfg)`` or
    ``Reservoir(n_inputs=8, n_units=400, leak_rate=0.01)``. Weights are read-only.
    """

    def __init__(self, config: ReservoirConfig | None = None, **kwargs: Any) -> None:
        """From `config`, or from ReservoirConfig keyword fields (not both)."""
        if config is None:
            config = ReservoirConfig(**kwargs)
        elif kwargs:
            raise ConfigError("give either a ReservoirConfig or keyword fields, not both")
        elif not isinstance(config, ReservoirConfig):
            raise ConfigError(f"config must be a ReservoirConfig, got {type(config).__name__}")
        self.config = config
        self._set_weights(*_generate_weights(config))

    @classmethod
    def from_config(cls, config: ReservoirConfig) -> Reservoir:
        """Same as Reservoir(config)."""
        return cls(config)

    @classmethod
    def from_weights(
        cls, config: ReservoirConfig, W_in: ArrayLike, W: ArrayLike, bias: ArrayLike
    ) -> Reservoir:
        """Reservoir with given weights W_in (n_units, n_inputs), W (n_units, n_units), bias."""
        self = cls.__new__(cls)
        self.config = config
        dt = DTYPES[config.dtype]
        arrays = {"W_in": W_in, "W": W, "bias": bias}
        for name, shape in self._shapes().items():
            a = np.asarray(arrays[name])
            if a.shape != shape:
                raise ConfigError(f"{name} has shape {a.shape}, config needs {shape}")
            arrays[name] = a.astype(dt)
        self._set_weights(arrays["W_in"], arrays["W"], arrays["bias"])
        return self

    def _shapes(self) -> dict[str, tuple[int, ...]]:
        c = self.config
        return {"W_in": (c.n_units, c.n_inputs), "W": (c.n_units, c.n_units), "bias": (c.n_units,)}

    def _set_weights(self, W_in: np.ndarray, W: np.ndarray, bias: np.ndarray) -> None:
        dt = self.dtype
        self.W_in = np.array(W_in, dtype=dt)
        self.W = np.array(W, dtype=dt)
        self.bias = np.array(bias, dtype=dt)
        for a in (self.W_in, self.W, self.bias):
            a.setflags(write=False)
        a = self.config.leak_rate
        W64, Win64, b64 = (x.astype(np.float64) for x in (self.W, self.W_in, self.bias))
        if self.config.leak_form == "paper":
            # eq. (1) rearranged: x' = tanh((a W + (1 - a) I) x + a W_in u + a b)
            W64 = a * W64
            W64[np.diag_indices_from(W64)] += 1.0 - a
            Win64 = a * Win64
            b64 = a * b64
        # Transposed copies: states are rows, x' = x @ W.T
        self._Wt = np.ascontiguousarray(W64.T, dtype=dt)
        self._Win_t = np.ascontiguousarray(Win64.T, dtype=dt)
        self._b = b64.astype(dt)
        self._a = dt.type(a)
        # the product of a step: W' as a sparse matrix, else block by block (one dense block)
        self._csr = None
        self._Wt_blocks = []
        if np.count_nonzero(self._Wt) <= _SPARSE_BELOW * self._Wt.size:
            Wp = self._Wt.T  # W' itself: row i holds the weights into unit i
            rows, cols = np.nonzero(Wp)
            indptr = np.zeros(Wp.shape[0] + 1, np.int64)
            np.cumsum(np.bincount(rows, minlength=Wp.shape[0]), out=indptr[1:])
            self._csr = (indptr, cols.astype(np.int64), np.ascontiguousarray(Wp[rows, cols]))
        else:
            self._Wt_blocks = [
                (sl, np.ascontiguousarray(self._Wt[sl, sl])) for sl in _diagonal_blocks(self._Wt)
            ]

    # config shortcuts
    @property
    def n_inputs(self) -> int:
        """Number of inputs."""
        return self.config.n_inputs

    @property
    def n_units(self) -> int:
        """Number of reservoir units."""
        return self.config.n_units

    @property
    def leak_rate(self) -> float:
        """Leak rate a."""
        return self.config.leak_rate

    @property
    def spectral_radius(self) -> float:
        """Requested spectral radius of W."""
        return self.config.spectral_radius

    @property
    def input_density(self) -> float:
        """Fraction of non-zero input weights."""
        return self.config.input_density

    @property
    def input_scaling(self) -> float | tuple[float, ...]:
        """Input scale (scalar or per input)."""
        return self.config.input_scaling

    @property
    def bias_scaling(self) -> float:
        """Bias scale."""
        return self.config.bias_scaling

    @property
    def leak_form(self) -> str:
        """Leak form: 'paper' or 'standard'."""
        return self.config.leak_form

    @property
    def seed(self) -> int:
        """Seed of the weights."""
        return self.config.seed

    @property
    def dtype(self) -> np.dtype:
        """dtype of weights, states and outputs."""
        return np.dtype(DTYPES[self.config.dtype])

    def run(
        self, U: ArrayLike, x0: ArrayLike | None = None, return_final: bool = False
    ) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
        """U (T, n_inputs) -> states (T, n_units); U (B, T, n_inputs) -> (B, T, n_units).

        Starts from x0 ((n_units,), or (B, n_units) for a batch; default zeros). With
        `return_final`, also returns the last state ((n_units,) or (B, n_units)), which is x0 when
        T = 0. Inputs are cast to the reservoir dtype.
        """
        dt = self.dtype
        N = self.n_units
        U = np.asarray(U, dtype=dt)
        if U.ndim not in (2, 3) or U.shape[-1] != self.n_inputs:
            raise ConfigError(
                f"inputs must have shape (T, {self.n_inputs}) or (B, T, {self.n_inputs}), "
                f"got {U.shape}"
            )
        state_shape = U.shape[:-2] + (N,)
        if x0 is None:
            x = np.zeros(state_shape, dt)
        else:
            x = np.asarray(x0, dtype=dt)
            if x.shape == (N,) and U.ndim == 3:
                x = np.broadcast_to(x, state_shape)
            if x.shape != state_shape:
                raise ConfigError(f"x0 must have shape {(N,)} or {state_shape}, got {x.shape}")
        X = np.matmul(U, self._Win_t)  # input drive for the whole sequence in one matmul
        X += self._b
        # Time-major (T, B, N) view, B = 1 for one sequence: Xt[t] becomes the state after step t.
        Xt = X[:, None, :] if U.ndim == 2 else X.transpose(1, 0, 2)
        x = x.reshape(Xt.shape[1:])
        T, B = Xt.shape[:2]
        # A large batch runs as two halves, on two threads where there are two cores: the same
        # halves wherever they run, so the states do not depend on the number of cores.
        if B >= 2 * _MIN_HALF and B * T * N * N >= _THREAD_WORK:
            groups = [slice(0, B // 2), slice(B // 2, B)]
        else:
            groups = [slice(0, B)]
        thread_map(lambda g: self._steps(Xt[:, g], x[g]), groups)
        if not return_final:
            return X
        last = Xt[-1] if T else x
        return X, np.array(last.reshape(state_shape), dtype=dt)

    def _steps(self, Xt: np.ndarray, x: np.ndarray) -> None:
        """The time loop: input drives Xt (T, B, N) become the states, in place; x (B, N) x(0)."""
        buf = np.empty(Xt.shape[1:], self.dtype)
        Wt, blocks = self._Wt, self._Wt_blocks
        a = self._a
        leaky = self.config.leak_form == "standard" and self.config.leak_rate != 1.0
        for xt in Xt:
            if self._csr is not None:
                _sparse_product(*self._csr, x, buf)
            elif len(blocks) == 1:
                np.dot(x, Wt, out=buf)  # gemv for B = 1, gemm otherwise
            else:
                for sl, Wb in blocks:
                    buf[:, sl] = x[:, sl] @ Wb
            if leaky:
                buf += xt
                np.tanh(buf, out=buf)
                _leak_into(x, buf, a, xt)
            else:
                xt += buf
                np.tanh(xt, out=xt)
            x = xt

    def step(self, x: ArrayLike, u: ArrayLike) -> np.ndarray:
        """One update: x (B, n_units), u (B, n_inputs) -> new x (B, n_units); also unbatched."""
        u = np.asarray(u, dtype=self.dtype)
        if u.ndim not in (1, 2):
            raise ConfigError(f"u must have shape (n_inputs,) or (B, n_inputs), got {u.shape}")
        return self.run(u[..., None, :], x0=x)[..., 0, :]

    # persistence
    def to_arrays(self, prefix: str = "") -> dict[str, np.ndarray]:
        """The weight arrays to store: {prefix + 'W_in', prefix + 'W', prefix + 'bias'}."""
        return {prefix + "W_in": self.W_in, prefix + "W": self.W, prefix + "bias": self.bias}

    def to_meta(self) -> dict[str, Any]:
        """JSON-able config (every parameter, seed included)."""
        return self.config.to_dict()

    @classmethod
    def from_arrays(
        cls,
        arrays: Mapping[str, np.ndarray],
        meta: Mapping[str, Any],
        prefix: str = "",
        source: str = "",
    ) -> Reservoir:
        """Rebuild from `to_arrays`/`to_meta` output; FileFormatError naming `source` and field."""
        where = f"{source}: " if source else ""
        try:
            config = ReservoirConfig.from_dict(meta)
        except (ConfigError, TypeError) as e:
            raise FileFormatError(f"{where}invalid reservoir config ({e})") from None
        self = cls.__new__(cls)
        self.config = config
        dt = DTYPES[config.dtype]
        got = {}
        for name, shape in self._shapes().items():
            key = prefix + name
            if key not in arrays:
                raise FileFormatError(f"{where}missing array '{key}'")
            arr = arrays[key]
            if arr.shape != shape:
                raise FileFormatError(
                    f"{where}array '{key}' has shape {arr.shape}, config expects {shape}"
                )
            if arr.dtype != dt:
                raise FileFormatError(
                    f"{where}array '{key}' has dtype {arr.dtype}, config expects {config.dtype}"
                )
            got[name] = arr
        self._set_weights(got["W_in"], got["W"], got["bias"])
        return self

    def __repr__(self) -> str:
        c = self.config
        return (
            f"Reservoir(n_inputs={c.n_inputs}, n_units={c.n_units}, leak_rate={c.leak_rate}, "
            f"leak_form={c.leak_form!r}, dtype={c.dtype!r}, seed={c.seed})"
        )


def _diagonal_blocks(W: np.ndarray) -> list[slice]:
    """The K equal diagonal blocks of W (N, N) if all its other entries are zero, else [all]."""
    N = W.shape[0]
    nz = np.flatnonzero(W[0])
    n = int(nz[-1]) + 1 if nz.size else N
    if n < N and N % n == 0:
        off = ~np.kron(np.eye(N // n, dtype=bool), np.ones((n, n), dtype=bool))
        if not W[off].any():
            return [slice(i, i + n) for i in range(0, N, n)]
    return [slice(0, N)]


@one_blas_thread
def _generate_weights(c: ReservoirConfig) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(W_in, W, bias) in float64 from the config's seed (see the module docstring)."""
    rng_in, rng_w, rng_b = np.random.default_rng(c.seed).spawn(3)
    r = rng_in.random((c.n_units, c.n_inputs))
    d = c.input_density
    W_in = np.where(r < d / 2, 1.0, np.where(r < d, -1.0, 0.0))
    W_in *= np.asarray(c.input_scaling, dtype=np.float64)
    W = rng_w.standard_normal((c.n_units, c.n_units))
    if c.connectivity < 1.0:
        W *= rng_w.random((c.n_units, c.n_units)) < c.connectivity
    radius = float(np.max(np.abs(np.linalg.eigvals(W))))
    W *= c.spectral_radius / radius
    bias = rng_b.uniform(-1.0, 1.0, c.n_units) * c.bias_scaling
    return W_in, W, bias


__all__ = [
    "DTYPES",
    "ESN_FORMAT_VERSION",
    "ESN_KIND",
    "ESN_LEGACY_VERSIONS",
    "LEAK_FORMS",
    "Reservoir",
    "ReservoirConfig",
    "load_modules",
    "save_modules",
]
