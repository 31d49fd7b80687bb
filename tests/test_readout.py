"""Tests of rcnav.readout (streaming least squares, WTA) and rcnav.resample."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from rcnav.errors import ConfigError, FileFormatError
from rcnav.esn.readout import Readout, RidgeAccumulator, fit_readout, group_argmax, winner_take_all
from rcnav.esn.resample import downsample, upsample


def lstsq_ref(X, Y):
    """Minimum-norm least squares on the stacked M = [X, 1]: (W_out (m, n), bias (m,))."""
    M = np.hstack([X, np.ones((len(X), 1))])
    sol = np.linalg.lstsq(M, Y, rcond=None)[0]
    return sol[:-1].T, sol[-1]


def ridge_ref(X, Y, ridge):
    M = np.hstack([X, np.ones((len(X), 1))])
    D = np.eye(M.shape[1])
    D[-1, -1] = 0.0
    sol = np.linalg.solve(M.T @ M + ridge * D, M.T @ Y)
    return sol[:-1].T, sol[-1]


def data(B=3, T=200, n=12, m=4, seed=0):
    rng = np.random.default_rng(seed)
    X = rng.standard_normal((B, T, n))
    W = rng.standard_normal((m, n))
    Y = X @ W.T + rng.standard_normal(m) + 0.1 * rng.standard_normal((B, T, m))
    return X, Y


def assert_readout(ro, ref, tol=1e-9):
    W, b = ref
    np.testing.assert_allclose(ro.W_out, W, rtol=0, atol=tol)
    np.testing.assert_allclose(ro.bias, b, rtol=0, atol=tol)


# --- streaming least squares ----------------------------------------------------------------------


def test_streaming_equals_lstsq_on_stacked_matrix():
    X, Y = data()
    acc = RidgeAccumulator(12, 4)
    acc.add(X[0, :70], Y[0, :70])  # chunks of one sequence
    acc.add(X[0, 70:], Y[0, 70:])
    acc.add(X[1:], Y[1:])  # a batch
    assert acc.n_rows == 600
    assert_readout(acc.solve(), lstsq_ref(X.reshape(-1, 12), Y.reshape(-1, 4)))
    assert_readout(fit_readout(X, Y), lstsq_ref(X.reshape(-1, 12), Y.reshape(-1, 4)))


def test_washout_per_sequence():
    X, Y = data()
    ref = lstsq_ref(X[:, 25:].reshape(-1, 12), Y[:, 25:].reshape(-1, 4))
    assert_readout(fit_readout(X, Y, washout=25), ref)
    seqs = [X[0], X[1, :150], X[2, :90]]
    tgts = [Y[0], Y[1, :150], Y[2, :90]]
    ref = lstsq_ref(np.vstack([s[25:] for s in seqs]), np.vstack([t[25:] for t in tgts]))
    assert_readout(fit_readout(seqs, tgts, washout=25), ref)


def test_boolean_mask_excludes_samples_even_nan_targets():
    X, Y = data()
    mask = np.random.default_rng(1).random((3, 200)) > 0.3
    Y = Y.copy()
    Y[~mask] = np.nan
    ref = lstsq_ref(X[mask], Y[mask])
    ro = fit_readout(X, Y, mask=mask)
    assert_readout(ro, ref)
    # mask and washout together
    m2 = mask.copy()
    m2[:, :10] = False
    assert_readout(fit_readout(X, Y, mask=mask, washout=10), lstsq_ref(X[m2], Y[m2]))


def test_float_weights_are_weighted_least_squares():
    X, Y = data()
    w = np.random.default_rng(2).random((3, 200)) * 2
    w[0, :50] = 0.0
    s = np.sqrt(w.reshape(-1))[:, None]
    Xf, Yf = X.reshape(-1, 12), Y.reshape(-1, 4)
    M = np.hstack([Xf, np.ones((len(Xf), 1))]) * s
    sol = np.linalg.lstsq(M, Yf * s, rcond=None)[0]
    assert_readout(fit_readout(X, Y, mask=w), (sol[:-1].T, sol[-1]))


def test_per_output_mask_gives_each_output_its_samples():
    X, Y = data(m=3)
    rng = np.random.default_rng(3)
    mask = np.ones((3, 200, 3), bool)
    mask[..., 1] = rng.random((3, 200)) > 0.5
    mask[:, :40, 2] = False
    mask[0] = True  # the first sequence goes in without a mask
    Y = Y.copy()
    Y[~mask] = np.nan
    acc = RidgeAccumulator(12, 3)
    acc.add(X[:1], Y[:1])  # shared first, promoted later
    acc.add(X[1:], Y[1:], mask=mask[1:])
    assert acc.per_output
    full = mask
    ro = acc.solve()
    for k in range(3):
        sel = full[..., k]
        W, b = lstsq_ref(X[sel], Y[sel][:, k : k + 1])
        np.testing.assert_allclose(ro.W_out[k], W[0], atol=1e-9)
        np.testing.assert_allclose(ro.bias[k], b[0], atol=1e-9)
    # a per-output mask with identical columns stays shared
    acc2 = RidgeAccumulator(12, 3)
    acc2.add(X, np.nan_to_num(Y), mask=np.ones((3, 200, 3), bool))
    assert not acc2.per_output


def test_chunk_sums_on_threads_are_the_same_sums(monkeypatch):
    """The chunks' products are computed on threads and added in chunk order: bit-identical
    sums with any thread count, for shared, per-output and weighted masks."""
    import rcnav.esn.readout as readout
    import rcnav.parallel as threads

    X, Y = data(B=4, T=300, n=40, m=3, seed=5)
    rng = np.random.default_rng(6)
    mask = np.ones((4, 300, 3), bool)
    mask[..., 2] = rng.random((4, 300)) > 0.3
    weights = rng.uniform(0, 2, (4, 300))
    monkeypatch.setattr(readout, "_CHUNK_ROWS", 128)
    sums = {}
    for n in (1, 2, 3):
        monkeypatch.setattr(threads, "thread_count", lambda n=n: n)
        accs = [RidgeAccumulator(40, 3) for _ in range(3)]
        accs[0].add(X, Y, washout=7)
        accs[1].add(X[:1], Y[:1])
        accs[1].add(X[1:], Y[1:], mask=mask[1:], washout=7)
        accs[2].add(X, Y, mask=weights)
        sums[n] = [(a._A.copy(), a._B.copy(), a.weight_sum, a.per_output) for a in accs]
    for n in (2, 3):
        for (A1, B1, w1, p1), (A, B, w, p) in zip(sums[1], sums[n], strict=True):
            np.testing.assert_array_equal(A, A1)
            np.testing.assert_array_equal(B, B1)
            np.testing.assert_array_equal(w, w1)
            assert p == p1
    assert [s[3] for s in sums[1]] == [False, True, False]


@pytest.mark.parametrize("ridge", [1e-3, 1.0, 50.0])
def test_ridge_matches_closed_form_bias_unpenalised(ridge):
    X, Y = data()
    Xf, Yf = X.reshape(-1, 12), Y.reshape(-1, 4)
    assert_readout(fit_readout(X, Y, ridge=ridge), ridge_ref(Xf, Yf, ridge), tol=1e-8)


def test_huge_ridge_leaves_only_the_mean():
    X, Y = data()
    ro = fit_readout(X, Y, ridge=1e12)
    assert np.abs(ro.W_out).max() < 1e-6
    np.testing.assert_allclose(ro.bias, Y.reshape(-1, 4).mean(axis=0), atol=1e-5)


def test_rank_deficient_gives_minimum_norm_solution():
    X, Y = data(B=1, T=300, n=6)
    X = X[0]
    Xd = np.hstack([X, X[:, :2], np.full((300, 1), 2.0), np.zeros((300, 1))])  # dupes, constant
    ro = fit_readout(Xd, Y[0])
    assert_readout(ro, lstsq_ref(Xd, Y[0]), tol=1e-8)
    # fewer samples than features
    assert_readout(fit_readout(X[:4], Y[0, :4]), lstsq_ref(X[:4], Y[0, :4]), tol=1e-8)


def test_float32_states_accumulate_in_float64():
    X, Y = data()
    X32 = X.astype(np.float32)
    ro32 = fit_readout(X32, Y)
    ref = lstsq_ref(X32.astype(np.float64).reshape(-1, 12), Y.reshape(-1, 4))
    assert_readout(ro32, ref)
    assert ro32.W_out.dtype == np.float64


def test_single_output_targets_may_be_1d():
    X, Y = data(m=1)
    ro = fit_readout(X[0], Y[0, :, 0])
    assert ro.n_outputs == 1
    assert_readout(ro, lstsq_ref(X[0], Y[0]))


def test_accumulator_errors():
    acc = RidgeAccumulator(5, 2)
    with pytest.raises(ConfigError, match="states"):
        acc.add(np.zeros((10, 4)), np.zeros((10, 2)))
    with pytest.raises(ConfigError, match="targets"):
        acc.add(np.zeros((10, 5)), np.zeros((9, 2)))
    with pytest.raises(ConfigError, match="mask"):
        acc.add(np.zeros((10, 5)), np.zeros((10, 2)), mask=np.ones(9, bool))
    with pytest.raises(ConfigError, match="mask"):
        acc.add(np.zeros((10, 5)), np.zeros((10, 2)), mask=-np.ones(10))
    with pytest.raises(ConfigError, match="washout"):
        acc.add(np.zeros((10, 5)), np.zeros((10, 2)), washout=-1)
    acc.add(np.ones((10, 5)), np.zeros((10, 2)), washout=10)
    with pytest.raises(ConfigError, match="no training samples"):
        acc.solve()
    with pytest.raises(ConfigError, match="ridge"):
        acc.solve(ridge=-1.0)
    with pytest.raises(ConfigError, match="n_features"):
        RidgeAccumulator(0, 2)


# --- Readout --------------------------------------------------------------------------------------


def test_readout_predict_shapes_and_dtype():
    rng = np.random.default_rng(0)
    ro = Readout(rng.standard_normal((3, 7)), rng.standard_normal(3))
    X = rng.standard_normal((2, 5, 7))
    Y = ro(X)
    assert Y.shape == (2, 5, 3) and Y.dtype == np.float64
    np.testing.assert_allclose(Y, X @ ro.W_out.T + ro.bias)
    assert ro.predict(X[0, 0]).shape == (3,)
    Y32 = ro(X.astype(np.float32))
    assert Y32.dtype == np.float32
    np.testing.assert_allclose(Y32, Y, atol=1e-5)
    with pytest.raises(ConfigError, match="7"):
        ro(np.zeros((4, 6)))


def test_readout_arrays_round_trip_and_errors():
    ro = Readout(np.arange(6.0).reshape(2, 3), [1.0, 2.0], ridge=0.5)
    back = Readout.from_arrays(ro.to_arrays("p."), ro.to_meta(), prefix="p.")
    assert np.array_equal(back.W_out, ro.W_out) and back.ridge == 0.5
    bad = {"p.W_out": np.zeros((2, 4)), "p.bias": np.zeros(2)}
    with pytest.raises(FileFormatError, match=r"f\.npz: array 'p\.W_out' has shape"):
        Readout.from_arrays(bad, ro.to_meta(), prefix="p.", source="f.npz")
    with pytest.raises(FileFormatError, match="metadata"):
        Readout.from_arrays(ro.to_arrays(), {"n_outputs": 2})


# --- winner-take-all ------------------------------------------------------------------------------


@settings(max_examples=60, deadline=None)
@given(
    groups=st.lists(st.integers(1, 5), min_size=1, max_size=3),
    lead=st.lists(st.integers(0, 4), max_size=2),
    data=st.data(),
)
def test_wta_exactly_one_winner_per_group(groups, lead, data):
    n = sum(groups)
    Y = data.draw(hnp.arrays(np.float64, tuple(lead) + (n,), elements=st.floats(-5, 5, width=32)))
    G = winner_take_all(Y, groups)
    idx = group_argmax(Y, groups)
    assert G.shape == Y.shape and G.dtype == Y.dtype
    assert idx.shape == tuple(lead) + (len(groups),)
    assert set(np.unique(G)) <= {-1.0, 1.0}
    start = 0
    for g, k in enumerate(groups):
        block, Yb = G[..., start : start + k], Y[..., start : start + k]
        assert np.all((block == 1).sum(axis=-1) == 1)
        win = np.argmax(block, axis=-1)
        np.testing.assert_array_equal(win, idx[..., g])
        # the winner holds the group's maximum, and the first one on ties
        np.testing.assert_array_equal(win, np.argmax(Yb, axis=-1))
        start += k


def test_wta_examples_and_errors():
    Y = np.array([[0.1, 0.9, 0.2, 0.3, 0.5, 0.5, -1.0, 0.0]], np.float32)
    G = winner_take_all(Y, (4, 4))
    np.testing.assert_array_equal(G, [[-1, 1, -1, -1, 1, -1, -1, -1]])
    assert G.dtype == np.float32
    np.testing.assert_array_equal(group_argmax(Y, (4, 4)), [[1, 0]])
    with pytest.raises(ConfigError, match="sum"):
        winner_take_all(Y, (4, 3))
    with pytest.raises(ConfigError, match="groups"):
        winner_take_all(Y, (8, 0))


# --- resampling -----------------------------------------------------------------------------------


@settings(max_examples=50, deadline=None)
@given(
    B=st.integers(0, 3),
    T=st.integers(0, 40),
    n=st.integers(1, 4),
    d=st.integers(1, 7),
    seed=st.integers(0, 100),
)
def test_downsample_against_loops(B, T, n, d, seed):
    X = np.random.default_rng(seed).standard_normal((B, T, n))
    nb = T // d
    dec = downsample(X, d, "decimate")
    avg = downsample(X, d, "average")
    assert dec.shape == avg.shape == (B, nb, n)
    for b in range(B):
        for k in range(nb):
            np.testing.assert_array_equal(dec[b, k], X[b, k * d + d - 1])
            np.testing.assert_allclose(avg[b, k], sum(X[b, k * d + j] for j in range(d)) / d)
    np.testing.assert_array_equal(downsample(X[0], d) if B else dec, dec[0] if B else dec)


def test_downsample_keeps_dtype_drops_incomplete_block_and_axis():
    X = np.arange(23.0, dtype=np.float32).reshape(23, 1)
    dec = downsample(X, 5)
    np.testing.assert_array_equal(dec[:, 0], [4, 9, 14, 19])
    assert dec.dtype == np.float32
    avg = downsample(X, 5, "average")
    np.testing.assert_array_equal(avg[:, 0], [2, 7, 12, 17])
    assert avg.dtype == np.float32
    labels = np.arange(12).reshape(2, 6)  # (B, T) labels
    np.testing.assert_array_equal(downsample(labels, 3, axis=-1), [[2, 5], [8, 11]])
    np.testing.assert_array_equal(downsample(np.arange(7), 2, axis=0), [1, 3, 5])
    assert downsample(np.arange(4), 2, "average", axis=0).dtype == np.float64
    with pytest.raises(ConfigError, match="axis"):
        downsample(np.arange(7), 2)
    with pytest.raises(ConfigError, match="method"):
        downsample(X, 2, "resample")
    with pytest.raises(ConfigError, match="factor"):
        downsample(X, 0)


@settings(max_examples=40, deadline=None)
@given(T=st.integers(0, 20), d=st.integers(1, 6), seed=st.integers(0, 100))
def test_upsample_holds_and_inverts_downsample(T, d, seed):
    Y = np.random.default_rng(seed).standard_normal((2, T, 3))
    up = upsample(Y, d)
    assert up.shape == (2, T * d, 3)
    for t in range(T * d):
        np.testing.assert_array_equal(up[:, t], Y[:, t // d])
    np.testing.assert_array_equal(downsample(up, d, "decimate"), Y)
    np.testing.assert_allclose(downsample(up, d, "average"), Y, rtol=1e-12, atol=1e-15)


def test_upsample_to_length():
    Y = np.array([[1.0], [2.0], [3.0]])
    np.testing.assert_array_equal(upsample(Y, 2, length=5)[:, 0], [1, 1, 2, 2, 3])
    np.testing.assert_array_equal(upsample(Y, 2, length=8)[:, 0], [1, 1, 2, 2, 3, 3, 3, 3])
    np.testing.assert_array_equal(upsample(np.array([1, 2]), 3, axis=0), [1, 1, 1, 2, 2, 2])
    with pytest.raises(ConfigError, match="empty"):
        upsample(Y[:0], 2, length=3)
    with pytest.raises(ConfigError, match="length"):
        upsample(Y, 2, length=-1)


def test_chunk_rows_cross_sequences_as_the_flattened_states(monkeypatch):
    """Chunks read straight from (B, T, n) states, across sequence ends and after a washout,
    hold the rows of the flattened states: the same sums as M^T M of the whole M, per mask."""
    import rcnav.esn.readout as readout

    rng = np.random.default_rng(8)
    X = rng.standard_normal((3, 50, 6)).astype(np.float32)
    Y = rng.standard_normal((3, 50, 2))
    mask = np.ones((3, 50, 2), bool)
    mask[..., 1] = rng.random((3, 50)) > 0.4
    out = np.empty((31, 6), np.float32)
    readout.rows_into(X[:, 5:], slice(40, 71), out)
    np.testing.assert_array_equal(out, X[:, 5:].reshape(-1, 6)[40:71])
    monkeypatch.setattr(readout, "_CHUNK_ROWS", 32)  # chunks end inside sequences
    acc = RidgeAccumulator(6, 2)
    acc.add(X, Y, mask=mask, washout=5)
    M = np.hstack([X[:, 5:].reshape(-1, 6).astype(np.float64), np.ones((135, 1))])
    keep = mask[:, 5:].reshape(-1, 2)
    for k in range(2):
        Mk = M[keep[:, k]]
        np.testing.assert_allclose(acc._A[k], Mk.T @ Mk, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(acc._B[:, k], Mk.T @ Y[:, 5:].reshape(-1, 2)[keep[:, k], k])
    assert acc.n_rows == 135
