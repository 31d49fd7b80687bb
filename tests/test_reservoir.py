"""Tests of rcnav.reservoir: config validation, weights, both leak forms, batching, persistence."""

import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rcnav.errors import ConfigError, FileFormatError
from rcnav.esn.readout import Readout
from rcnav.esn.reservoir import (
    ESN_FORMAT_VERSION,
    ESN_KIND,
    Reservoir,
    ReservoirConfig,
    load_modules,
    save_modules,
)
from rcnav.fileio import save_bundle, sidecar_path


def save_esn(path, reservoir, readout, extra_meta=None):
    """A bundle of the one module 'esn' (the tests' shorthand for `save_modules`)."""
    return save_modules(path, {"esn": (reservoir, readout)}, extra_meta)


def load_esn(path):
    """(reservoir, readout, extra) of a bundle of the one module 'esn'."""
    modules, extra = load_modules(path)
    assert list(modules) == ["esn"], sorted(modules)
    return (*modules["esn"], extra)


def small(**kw):
    base = dict(n_inputs=3, n_units=30, leak_rate=0.4, seed=5)
    base.update(kw)
    return Reservoir(**base)


def direct_run(res, U, x0=None):
    """Eq. (1) ("paper") or the standard form, transcribed literally, one step at a time."""
    a = res.leak_rate
    W, W_in, b = (np.asarray(m, dtype=np.float64) for m in (res.W, res.W_in, res.bias))
    x = np.zeros(res.n_units) if x0 is None else np.array(x0, dtype=np.float64)
    out = []
    for u in np.asarray(U, dtype=np.float64):
        if res.leak_form == "paper":
            x = np.tanh((1 - a) * x + a * (W_in @ u + W @ x + b))
        else:
            x = (1 - a) * x + a * np.tanh(W_in @ u + W @ x + b)
        out.append(x)
    return np.array(out)


# --- config ---------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "field, value",
    [
        ("n_units", -1),
        ("n_units", 0),
        ("n_units", 2.5),
        ("n_units", True),
        ("n_inputs", 0),
        ("leak_rate", 0.0),
        ("leak_rate", 1.5),
        ("leak_rate", -0.1),
        ("leak_rate", float("nan")),
        ("spectral_radius", -0.5),
        ("spectral_radius", float("inf")),
        ("input_density", -0.1),
        ("input_density", 1.01),
        ("input_scaling", float("nan")),
        ("input_scaling", (1.0, 2.0)),
        ("input_scaling", "big"),
        ("bias_scaling", -1.0),
        ("leak_form", "tanh-inside"),
        ("dtype", "float16"),
        ("seed", -3),
        ("seed", 1.5),
        ("connectivity", 0.0),
        ("connectivity", 1.5),
        ("connectivity", float("nan")),
    ],
)
def test_config_rejects_nonsense_naming_the_field(field, value):
    kw = dict(n_inputs=3)
    kw[field] = value
    with pytest.raises(ConfigError, match=field):
        ReservoirConfig(**kw)


def test_config_defaults_and_dict_round_trip():
    c = ReservoirConfig(n_inputs=3, input_scaling=[1, 2.5, 3])
    assert c.spectral_radius == 0.98 and c.leak_form == "paper" and c.dtype == "float64"
    assert c.input_scaling == (1.0, 2.5, 3.0)
    d = json.loads(json.dumps(c.to_dict()))
    assert ReservoirConfig.from_dict(d) == c
    with pytest.raises(ConfigError, match="unknown"):
        ReservoirConfig.from_dict({**d, "colour": "red"})


def test_keyword_and_config_construction_agree():
    c = ReservoirConfig(n_inputs=4, n_units=20, seed=3)
    a, b = Reservoir(c), Reservoir(n_inputs=4, n_units=20, seed=3)
    assert a.config == b.config
    assert np.array_equal(a.W, b.W) and np.array_equal(a.W_in, b.W_in)
    assert Reservoir.from_config(c).config == c
    with pytest.raises(ConfigError):
        Reservoir(c, n_units=5)


# --- weights --------------------------------------------------------------------------------------


@pytest.mark.parametrize("sr", [0.98, 0.5, 1.3])
@pytest.mark.parametrize("dtype", ["float64", "float32"])
def test_spectral_radius_as_requested(sr, dtype):
    res = small(n_units=80, spectral_radius=sr, dtype=dtype)
    radius = np.max(np.abs(np.linalg.eigvals(res.W.astype(np.float64))))
    assert radius == pytest.approx(sr, rel=1e-10 if dtype == "float64" else 1e-5)


def test_recurrent_weights_are_dense_gaussian():
    W = small(n_units=200, spectral_radius=1.0).W
    assert np.count_nonzero(W) == W.size
    # N(0, 1) rescaled: entries / their std are standard normal-ish with zero mean
    z = W / W.std()
    assert abs(z.mean()) < 0.02 and abs(np.mean(z**4) - 3.0) < 0.2


def test_determinism_by_seed():
    a, b, c = small(seed=11), small(seed=11), small(seed=12)
    for name in ("W", "W_in", "bias"):
        assert np.array_equal(getattr(a, name), getattr(b, name))
        assert not np.array_equal(getattr(a, name), getattr(c, name))
    # W is independent of the input layer
    assert np.array_equal(small(seed=11, n_inputs=7).W, a.W)
    # float32 weights are the float64 weights rounded
    assert np.array_equal(small(seed=11, dtype="float32").W, a.W.astype(np.float32))


@pytest.mark.parametrize("density", [0.3, 0.5, 0.0, 1.0])
def test_input_density_statistics(density):
    res = Reservoir(n_inputs=2000, n_units=50, input_density=density, input_scaling=1.0, seed=1)
    W_in = res.W_in
    assert set(np.unique(W_in)) <= {-1.0, 0.0, 1.0}
    n = W_in.size
    for value, p in ((1.0, density / 2), (-1.0, density / 2), (0.0, 1 - density)):
        frac = np.mean(W_in == value)
        assert abs(frac - p) <= 5 * np.sqrt(p * (1 - p) / n) + 1e-12


def test_input_scaling_per_input_column():
    scale = (3.0, 1.0, 0.5, 10.0)
    res = Reservoir(n_inputs=4, n_units=100, input_density=0.5, input_scaling=scale, seed=2)
    for j, s in enumerate(scale):
        assert set(np.unique(res.W_in[:, j])) == {-s, 0.0, s}
    ref = Reservoir(n_inputs=4, n_units=100, input_density=0.5, input_scaling=1.0, seed=2)
    assert np.array_equal(res.W_in, ref.W_in * np.array(scale))


def test_bias_uniform_times_scaling():
    b = np.concatenate(
        [Reservoir(n_inputs=2, n_units=100, bias_scaling=0.3, seed=s).bias for s in range(40)]
    )
    assert np.all(np.abs(b) <= 0.3)
    assert abs(b.mean()) < 0.02 and b.max() > 0.29 and b.min() < -0.29
    assert np.all(Reservoir(n_inputs=2, n_units=10, bias_scaling=0.0).bias == 0)


def test_weights_are_read_only():
    res = small()
    with pytest.raises(ValueError):
        res.W[0, 0] = 1.0


# --- dynamics -------------------------------------------------------------------------------------


def test_standard_form_reproduces_reservoirpy():
    rpy = pytest.importorskip("reservoirpy.nodes")
    U = np.random.default_rng(0).uniform(-1, 1, (300, 8))
    for leak in (0.3, 1.0):
        res = Reservoir(n_inputs=8, n_units=100, leak_rate=leak, leak_form="standard", seed=9)
        node = rpy.Reservoir(
            W=np.array(res.W), Win=np.array(res.W_in), bias=np.array(res.bias), lr=leak
        )
        expected = node.run(U)
        assert np.max(np.abs(res.run(U) - expected)) < 1e-10


@settings(max_examples=30, deadline=None)
@given(
    leak=st.floats(0.005, 1.0),
    form=st.sampled_from(["paper", "standard"]),
    seed=st.integers(0, 1000),
    n_units=st.integers(1, 25),
    n_inputs=st.integers(1, 4),
    scale=st.floats(0.1, 30.0),
)
def test_run_matches_direct_transcription(leak, form, seed, n_units, n_inputs, scale):
    res = Reservoir(
        n_inputs=n_inputs,
        n_units=n_units,
        leak_rate=leak,
        leak_form=form,
        seed=seed,
        input_scaling=scale,
        input_density=0.5,
    )
    U = np.random.default_rng(seed).uniform(-1, 1, (40, n_inputs))
    np.testing.assert_allclose(res.run(U), direct_run(res, U), rtol=0, atol=1e-12)


@pytest.mark.parametrize("form", ["paper", "standard"])
def test_block_diagonal_reservoir_runs_its_blocks_apart(form):
    """Reservoirs side by side (W block-diagonal) run block by block: each block's states are
    those of its reservoir alone, and they follow eq. (1) transcribed for the whole W."""
    parts = [small(n_units=20, leak_form=form, seed=s) for s in (1, 2, 3)]
    W = np.zeros((60, 60))
    for k, r in enumerate(parts):
        W[20 * k : 20 * (k + 1), 20 * k : 20 * (k + 1)] = r.W
    W_in = np.concatenate([r.W_in for r in parts])
    bias = np.concatenate([r.bias for r in parts])
    side = Reservoir.from_weights(
        ReservoirConfig(**{**parts[0].config.to_dict(), "n_units": 60}), W_in, W, bias
    )
    assert len(side._Wt_blocks) == 3
    U = np.random.default_rng(0).uniform(-1, 1, (5, 30, 3))
    X = side.run(U)
    np.testing.assert_array_equal(X, np.concatenate([r.run(U) for r in parts], axis=-1))
    np.testing.assert_allclose(X[2], direct_run(side, U[2]), rtol=0, atol=1e-12)
    # zeros at the end of row 0 alone do not make blocks: the whole W runs as one
    W2 = W.copy()
    W2[30, 5] = 0.3
    other = Reservoir.from_weights(side.config, W_in, W2, bias)
    assert len(other._Wt_blocks) == 1
    np.testing.assert_allclose(other.run(U[2]), direct_run(other, U[2]), rtol=0, atol=1e-12)


def test_paper_form_large_leak_and_tiny_leak():
    U = np.random.default_rng(1).uniform(-1, 1, (200, 3))
    for leak in (0.01, 1.0):
        res = small(leak_rate=leak, leak_form="paper", input_scaling=30.0)
        np.testing.assert_allclose(res.run(U), direct_run(res, U), rtol=0, atol=1e-12)


@pytest.mark.parametrize("form", ["paper", "standard"])
def test_echo_state_property(form):
    res = Reservoir(n_inputs=3, n_units=100, leak_rate=0.5, leak_form=form, seed=3)
    rng = np.random.default_rng(0)
    U = rng.uniform(-1, 1, (1500, 3))
    x0a, x0b = rng.uniform(-1, 1, (2, 100))
    d = np.linalg.norm(res.run(U, x0=x0a) - res.run(U, x0=x0b), axis=1)
    assert d[-1] < 1e-8 * d[0]


@pytest.mark.parametrize("form", ["paper", "standard"])
def test_batch_equals_per_sequence_and_step(form):
    res = small(leak_form=form, leak_rate=0.3)
    rng = np.random.default_rng(2)
    U = rng.uniform(-1, 1, (4, 25, 3))
    x0 = rng.uniform(-1, 1, (4, 30))
    X, xf = res.run(U, x0=x0, return_final=True)
    assert X.shape == (4, 25, 30) and xf.shape == (4, 30)
    for b in range(4):
        np.testing.assert_allclose(X[b], res.run(U[b], x0=x0[b]), rtol=0, atol=1e-13)
    np.testing.assert_array_equal(xf, X[:, -1])
    x = x0
    for t in range(25):
        x = res.step(x, U[:, t])
        assert x.shape == (4, 30)
    np.testing.assert_allclose(x, xf, rtol=0, atol=1e-13)
    # unbatched step, shared x0 broadcast over the batch
    np.testing.assert_allclose(res.step(x0[0], U[0, 0]), X[0, 0], rtol=0, atol=1e-13)
    Xs = res.run(U, x0=x0[1])
    np.testing.assert_allclose(Xs[2], res.run(U[2], x0=x0[1]), rtol=0, atol=1e-13)


@pytest.mark.parametrize("form", ["paper", "standard"])
def test_large_batch_runs_as_halves_on_any_thread_count(monkeypatch, form):
    """A large batch runs as two halves (on threads where there are cores): the states are those
    of the halves run on their own, bit for bit, with 1, 2 or 3 threads."""
    import rcnav.esn.reservoir as reservoir
    import rcnav.parallel as threads

    res = Reservoir(n_inputs=3, n_units=300, leak_rate=0.3, leak_form=form, seed=2)
    rng = np.random.default_rng(4)
    U = rng.uniform(-1, 1, (27, 40, 3))
    x0 = rng.uniform(-1, 1, (27, 300))
    halves = (slice(0, 13), slice(13, 27))
    ref = [res.run(U[h], x0=x0[h]) for h in halves]  # below the work threshold: one call each
    monkeypatch.setattr(reservoir, "_THREAD_WORK", 0)
    for n in (1, 2, 3):
        monkeypatch.setattr(threads, "thread_count", lambda n=n: n)
        X, xf = res.run(U, x0=x0, return_final=True)
        np.testing.assert_array_equal(X, np.concatenate(ref))
        np.testing.assert_array_equal(xf, X[:, -1])
        np.testing.assert_allclose(X, direct_run_batch(res, U, x0), rtol=0, atol=1e-12)
    # fewer than 16 sequences, or too little work, are not split
    calls = []
    monkeypatch.setattr(reservoir, "thread_map", lambda fn, items: calls.append(items) or [])
    res.run(U[:15], x0=x0[:15])
    res.run(U[:16], x0=x0[:16])
    monkeypatch.setattr(reservoir, "_THREAD_WORK", 16 * 40 * 300**2 + 1)
    res.run(U[:16], x0=x0[:16])
    assert [len(c) for c in calls] == [1, 2, 1]


def direct_run_batch(res, U, x0):
    return np.stack([direct_run(res, u, x) for u, x in zip(U, x0, strict=True)])


def test_run_in_chunks_continues_exactly():
    res = small()
    U = np.random.default_rng(3).uniform(-1, 1, (50, 3))
    X = res.run(U)
    A, xa = res.run(U[:20], return_final=True)
    B = res.run(U[20:], x0=xa)
    np.testing.assert_array_equal(np.concatenate([A, B]), X)
    E, xe = res.run(U[:0], x0=xa, return_final=True)
    assert E.shape == (0, 30)
    np.testing.assert_array_equal(xe, xa)


@pytest.mark.parametrize("form", ["paper", "standard"])
def test_dtype_flows_through(form):
    r32 = small(dtype="float32", leak_form=form)
    r64 = small(dtype="float64", leak_form=form)
    assert r32.W.dtype == r32.W_in.dtype == r32.bias.dtype == np.float32
    U = np.random.default_rng(4).uniform(-1, 1, (2, 30, 3))  # float64 input is cast
    X32, x32 = r32.run(U, return_final=True)
    assert X32.dtype == x32.dtype == np.float32
    assert r32.step(x32, U[:, 0]).dtype == np.float32
    assert r64.run(U.astype(np.float32)).dtype == np.float64
    np.testing.assert_allclose(X32, r64.run(U), atol=1e-4)


def test_run_shape_errors():
    res = small()
    with pytest.raises(ConfigError, match="inputs"):
        res.run(np.zeros((10, 4)))
    with pytest.raises(ConfigError, match="inputs"):
        res.run(np.zeros(3))
    with pytest.raises(ConfigError, match="x0"):
        res.run(np.zeros((10, 3)), x0=np.zeros(29))
    with pytest.raises(ConfigError, match="x0"):
        res.run(np.zeros((2, 10, 3)), x0=np.zeros((3, 30)))


# --- persistence ----------------------------------------------------------------------------------


def trained_pair(dtype="float64", seed=0, n_out=2):
    res = Reservoir(
        n_inputs=3, n_units=20, leak_rate=0.2, input_scaling=(1, 2, 3), seed=seed, dtype=dtype
    )
    rng = np.random.default_rng(seed)
    ro = Readout(rng.standard_normal((n_out, 20)), rng.standard_normal(n_out), ridge=1e-3)
    return res, ro


@pytest.mark.parametrize("dtype", ["float64", "float32"])
def test_save_load_round_trip_exact(tmp_path, dtype):
    res, ro = trained_pair(dtype)
    path = save_esn(tmp_path / "m.npz", res, ro, extra_meta={"d_t": 10, "note": "loc"})
    res2, ro2, extra = load_esn(path)
    assert extra == {"d_t": 10, "note": "loc"}
    assert res2.config == res.config
    for name in ("W", "W_in", "bias"):
        a, b = getattr(res, name), getattr(res2, name)
        assert a.dtype == b.dtype and np.array_equal(a, b)
    assert np.array_equal(ro.W_out, ro2.W_out) and np.array_equal(ro.bias, ro2.bias)
    assert ro2.ridge == ro.ridge
    U = np.random.default_rng(0).uniform(-1, 1, (30, 3))
    np.testing.assert_array_equal(res.run(U), res2.run(U))
    meta = json.loads(sidecar_path(path).read_text())
    assert meta["modules"]["esn"]["reservoir"]["seed"] == 0


def test_several_modules_in_one_bundle(tmp_path):
    loc, nav = trained_pair(seed=1, n_out=8), trained_pair(seed=2, n_out=2)
    path = save_modules(tmp_path / "h.npz", {"localization": loc, "navigation": nav})
    mods, extra = load_modules(path)
    assert set(mods) == {"localization", "navigation"} and extra == {}
    assert np.array_equal(mods["navigation"][0].W, nav[0].W)
    assert mods["localization"][1].n_outputs == 8
    # to_arrays / from_arrays with a prefix, as a caller writing its own bundle would
    arrays = loc[0].to_arrays("x.")
    back = Reservoir.from_arrays(arrays, loc[0].to_meta(), prefix="x.")
    assert np.array_equal(back.W_in, loc[0].W_in)


def test_corrupt_file_rejected(tmp_path):
    path = save_esn(tmp_path / "m.npz", *trained_pair())
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0xFF
    path.write_bytes(bytes(data))
    with pytest.raises(FileFormatError, match="corrupt"):
        load_esn(path)


def test_wrong_version_and_kind_rejected(tmp_path):
    path = save_esn(tmp_path / "m.npz", *trained_pair())
    side = sidecar_path(path)
    meta = json.loads(side.read_text())
    side.write_text(json.dumps({**meta, "format_version": ESN_FORMAT_VERSION + 1}))
    with pytest.raises(FileFormatError, match="format_version"):
        load_esn(path)
    side.write_text(json.dumps({**meta, "kind": "rcnav.dataset"}))
    with pytest.raises(FileFormatError, match="kind"):
        load_esn(path)
    side.unlink()
    with pytest.raises(FileFormatError, match="sidecar"):
        load_esn(path)


def test_mismatched_shapes_and_config_rejected(tmp_path):
    res, ro = trained_pair()
    meta = {"modules": {"esn": {"reservoir": res.to_meta(), "readout": ro.to_meta()}}, "extra": {}}
    arrays = {**res.to_arrays("esn."), **ro.to_arrays("esn.readout.")}
    bad = dict(arrays)
    bad["esn.W"] = np.zeros((20, 19))
    path = save_bundle(tmp_path / "a.npz", ESN_KIND, ESN_FORMAT_VERSION, bad, meta)
    with pytest.raises(FileFormatError, match=r"a\.npz.*'esn\.W' has shape \(20, 19\)"):
        load_esn(path)
    bad = dict(arrays)
    bad["esn.readout.W_out"] = np.zeros((2, 21))
    path = save_bundle(tmp_path / "b.npz", ESN_KIND, ESN_FORMAT_VERSION, bad, meta)
    with pytest.raises(FileFormatError, match=r"'esn\.readout\.W_out'"):
        load_esn(path)
    bad = dict(arrays)
    bad["esn.W_in"] = arrays["esn.W_in"].astype(np.float32)
    path = save_bundle(tmp_path / "c.npz", ESN_KIND, ESN_FORMAT_VERSION, bad, meta)
    with pytest.raises(FileFormatError, match="dtype"):
        load_esn(path)
    bad = {k: v for k, v in arrays.items() if k != "esn.bias"}
    path = save_bundle(tmp_path / "d.npz", ESN_KIND, ESN_FORMAT_VERSION, bad, meta)
    with pytest.raises(FileFormatError, match="missing array 'esn.bias'"):
        load_esn(path)
    cfg = {**res.to_meta(), "leak_rate": 5.0}
    meta2 = {"modules": {"esn": {"reservoir": cfg, "readout": ro.to_meta()}}}
    path = save_bundle(tmp_path / "e.npz", ESN_KIND, ESN_FORMAT_VERSION, arrays, meta2)
    with pytest.raises(FileFormatError, match="leak_rate"):
        load_esn(path)


def test_save_checks_module_consistency(tmp_path):
    res, _ = trained_pair()
    with pytest.raises(ConfigError, match="features"):
        save_esn(tmp_path / "m.npz", res, Readout(np.zeros((2, 5)), np.zeros(2)))
    with pytest.raises(ConfigError, match="module name"):
        save_modules(tmp_path / "m.npz", {"bad name": trained_pair()})


def test_weights_do_not_depend_on_the_callers_blas_threads():
    """The spectral radius comes from an eigen-solver whose result depends on the BLAS thread
    count; the weights are generated on one thread, so they are the same however it is set."""
    from threadpoolctl import threadpool_limits

    cfg = ReservoirConfig(n_inputs=30, n_units=800, spectral_radius=0.9, seed=3)
    weights = []
    for n in (1, 2):
        with threadpool_limits(limits=n, user_api="blas"):
            weights.append(Reservoir(cfg).W)
    np.testing.assert_array_equal(weights[0], weights[1])


# --- sparse reservoirs (connectivity < 1) ---------------------------------------------------------


@pytest.mark.parametrize("c", [0.05, 0.1, 0.3])
def test_connectivity_is_the_fraction_of_nonzero_weights(c):
    n = 300
    sparse = small(n_units=n, connectivity=c, spectral_radius=0.9)
    dense = small(n_units=n, spectral_radius=0.9)
    nz = sparse.W != 0
    # binomial(n^2, c): within 5 standard deviations
    assert abs(nz.mean() - c) < 5 * np.sqrt(c * (1 - c) / n**2)
    radius = np.max(np.abs(np.linalg.eigvals(sparse.W)))
    assert radius == pytest.approx(0.9, rel=1e-10)
    # the kept entries are the dense draw's, rescaled by one factor
    ratio = sparse.W[nz] / dense.W[nz]
    np.testing.assert_allclose(ratio, ratio[0], rtol=1e-12)


def test_dense_weights_do_not_change_with_the_connectivity_field():
    """connectivity 1 (the default) draws no mask: W is N(0, 1) from the second child stream,
    rescaled, as before the field existed."""
    res = small(n_units=50, spectral_radius=0.98, seed=7)
    W = np.random.default_rng(7).spawn(3)[1].standard_normal((50, 50))
    W *= 0.98 / np.max(np.abs(np.linalg.eigvals(W)))
    np.testing.assert_array_equal(res.W, W)
    assert res._csr is None


@pytest.mark.parametrize("form", ["paper", "standard"])
@pytest.mark.parametrize("dtype", ["float64", "float32"])
def test_sparse_reservoir_runs_eq_1(form, dtype):
    res = small(n_units=120, leak_form=form, connectivity=0.05, input_scaling=2.0, dtype=dtype)
    assert res._csr is not None  # the sparse product is the one being tested
    U = np.random.default_rng(3).uniform(-1, 1, (3, 40, 3))
    X = res.run(U)
    tol = 1e-12 if dtype == "float64" else 2e-5
    for b in range(3):
        np.testing.assert_allclose(X[b], direct_run(res, U[b]), rtol=0, atol=tol)
    # batch, single sequence and step by step agree (to rounding, as the dense products)
    np.testing.assert_allclose(res.run(U[1]), X[1], rtol=0, atol=tol / 10)
    x = np.zeros((3, 120), dtype)
    for t in range(5):
        x = res.step(x, U[:, t])
    np.testing.assert_allclose(x, X[:, 4], rtol=0, atol=tol / 10)


def test_sparse_members_side_by_side_run_as_alone():
    """Sparse reservoirs stacked block-diagonally (navigation members) give each member's states
    bit for bit, as dense ones do."""
    parts = [small(n_units=60, connectivity=0.05, seed=s) for s in (1, 2)]
    W = np.zeros((120, 120))
    for k, r in enumerate(parts):
        W[60 * k : 60 * (k + 1), 60 * k : 60 * (k + 1)] = r.W
    side = Reservoir.from_weights(
        ReservoirConfig(**{**parts[0].config.to_dict(), "n_units": 120}),
        np.concatenate([r.W_in for r in parts]),
        W,
        np.concatenate([r.bias for r in parts]),
    )
    assert side._csr is not None
    U = np.random.default_rng(0).uniform(-1, 1, (4, 30, 3))
    np.testing.assert_array_equal(side.run(U), np.concatenate([r.run(U) for r in parts], axis=-1))


def test_sparse_reservoir_saved_and_loaded_runs_the_same(tmp_path):
    res = small(n_units=100, connectivity=0.05)
    ro = Readout(np.zeros((2, 100)), np.zeros(2), 1e-4)
    back, _, _ = load_esn(save_esn(tmp_path / "s.npz", res, ro))
    assert back.config.connectivity == 0.05 and back._csr is not None
    U = np.random.default_rng(1).uniform(-1, 1, (2, 25, 3))
    np.testing.assert_array_equal(back.run(U), res.run(U))
