"""RC-HC model: sizes, Table I defaults, training/closed-loop consistency, masking, persistence.

The datasets are small (tens of thousands of control steps) so the module runs in seconds; the
checks are properties and independent re-computations rather than quality thresholds, except for
the explicit localization requirement on a two-room world.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import re

import numpy as np
import pytest
from independent import write_signed_sidecar

from rcnav.env.simulator import SimParams, read_sensors, sample_poses
from rcnav.env.world import parse_world
from rcnav.errors import ConfigError, FileFormatError
from rcnav.experiment.closed_loop import localization_accuracy
from rcnav.rchc.config import HierarchyConfig
from rcnav.rchc.controller import Controller
from rcnav.rchc.model import RCHC, one_hot_pm
from rcnav.teacher.recording import Dataset, record

#: Like conftest's TWO_ROOM_TOML, but with rooms of different sizes (40 x 50 and 80 x 50).
#: TWO_ROOM_TOML itself is point-symmetric about its centre with the rooms swapped, so no
#: sensor-only localizer can tell its rooms apart (see test_two_room_fixture_is_point_symmetric).
ASYM_TWO_ROOM_TOML = """\
name = "two-asym"
size = [120.0, 50.0]

[[walls]]
points = [[40.0, 0.0], [40.0, 10.0]]
[[walls]]
points = [[40.0, 40.0], [40.0, 50.0]]

[[rooms]]
id = 1
polygon = [[0.0, 0.0], [40.0, 0.0], [40.0, 50.0], [0.0, 50.0]]
goal = true
[[rooms]]
id = 2
polygon = [[40.0, 0.0], [120.0, 0.0], [120.0, 50.0], [40.0, 50.0]]
goal = true

[[doors]]
rooms = [1, 2]
center = [40.0, 25.0]
"""

N_SENSORS = 8
MAX_SPEED = 300.0


@pytest.fixture(scope="module")
def two_room(two_room_text):
    return parse_world(two_room_text, "two.toml")


@pytest.fixture(scope="module")
def fresh_e1(e1):
    """An untrained model with the default (Table I) settings; tests must not train it."""
    return RCHC.create(e1)


@pytest.fixture(scope="module")
def e1_data(e1):
    return record(e1, 32_000, n_robots=16, seed=11)


@pytest.fixture(scope="module")
def e1_model(e1, e1_data):
    m = RCHC.create(e1, HierarchyConfig(seed=3))
    m.fit_localization([e1_data])
    m.fit_navigation([e1_data])
    return m


# ---------------------------------------------------------------- sizes and Table I


def test_sizes_follow_e1(e1, fresh_e1, e1_model):
    m = fresh_e1
    assert m.loc.n_inputs == N_SENSORS
    # the paper's n_i = 19, and 4 more for the previous-room trace (default)
    assert m.nav.n_inputs == 8 + 2 * 4 + 4 + 3 == 23
    paper = RCHC.create(e1, HierarchyConfig(room_trace_leak=0.0))
    assert paper.nav.n_inputs == 8 + 2 * 4 + 3 == 19
    assert m.loc_readout is None and m.nav_readout is None
    assert e1_model.loc_readout.n_outputs == 2 * e1.n_rooms == 8
    assert e1_model.loc_readout.n_features == e1_model.loc.n_units
    assert e1_model.nav_readout.n_outputs == 2
    assert e1_model.room_groups == (4, 4)


def test_sizes_follow_e2(e2):
    m = RCHC.create(e2)
    assert m.loc.n_inputs == N_SENSORS
    assert m.nav.n_inputs == 8 + 18 + 9 + 4 == 39
    assert RCHC.create(e2, HierarchyConfig(room_trace_leak=0.0)).nav.n_inputs == 8 + 18 + 4 == 30
    data = record(e2, 16_000, n_robots=8, seed=0)
    m.fit_localization([data])
    m.fit_navigation([data])
    assert m.loc_readout.n_outputs == 18
    assert m.predict_rooms(data.sensors).shape == (8, 2000 // 10, 2)
    assert m.held_loc(data.sensors).shape == (8, 2000, 18)


def test_sizes_follow_user_world(two_room):
    m = RCHC.create(two_room)
    assert m.nav.n_inputs == 8 + 4 + 2 + 2
    data = record(two_room, 12_000, n_robots=8, seed=0)
    m.fit_localization([data])
    m.fit_navigation([data])
    assert m.loc_readout.n_outputs == 4
    ctrl = Controller(m, 8)
    for t in range(20):
        cmd = ctrl.act(data.sensors[:, t], data.goal[:, t])
        assert cmd.shape == (8, 2)
    assert set(np.unique(ctrl.predicted_rooms())) <= {1, 2}


def test_table_one_defaults(fresh_e1):
    """Table I's values, but for the localization reservoir's 1000 units (Table I: 400)."""
    cfg = HierarchyConfig()
    assert fresh_e1.config == cfg
    loc, nav = cfg.loc, cfg.nav
    assert (loc.n_units, loc.leak_rate, loc.d_t, loc.input_density) == (1000, 0.01, 10, 0.3)
    assert (nav.n_units, nav.leak_rate, nav.d_t, nav.input_density) == (400, 1.0, 5, 0.5)
    m = fresh_e1
    assert m.loc.n_units == 1000 and m.nav.n_units == 400
    assert m.loc.leak_rate == 0.01 and m.nav.leak_rate == 1.0
    assert m.loc.dtype == np.float64 and m.nav.dtype == np.float64
    radius = np.max(np.abs(np.linalg.eigvals(m.loc.W)))
    assert radius == pytest.approx(0.98, abs=1e-9)
    # input density: fraction of non-zero input weights (3200 / 7600 Bernoulli draws)
    assert np.mean(m.loc.W_in != 0) == pytest.approx(0.3, abs=0.03)
    assert np.mean(m.nav.W_in != 0) == pytest.approx(0.5, abs=0.03)


def _small(seed: int, **kw) -> HierarchyConfig:
    base = HierarchyConfig()
    return HierarchyConfig(
        loc=dataclasses.replace(base.loc, n_units=60),
        nav=dataclasses.replace(base.nav, n_units=60),
        seed=seed,
        **kw,
    )


def test_nav_input_scalings(e1):
    """Each input's scaling times the module's own `input_scaling`, in the navigation and the
    memory reservoir alike."""
    cfg = _small(0, sensor_scaling=3.0, room_scaling=1.5, goal_scaling=2.0)
    cfg = dataclasses.replace(
        cfg,
        nav=dataclasses.replace(cfg.nav, input_scaling=2.0),
        memory=dataclasses.replace(cfg.memory, n_units=60, input_scaling=0.5),
    )
    m = RCHC.create(e1, cfg)
    want = [3.0] * 8 + [1.5] * 8 + [1.5] * 4 + [2.0] * 3  # the trace is scaled like the rooms
    for res, module in ((m.nav, cfg.nav), (m.mem, cfg.memory)):
        mags = np.abs(res.W_in)
        assert mags.shape[1] == len(want)
        for col, w in enumerate(want):
            nz = mags[:, col][mags[:, col] > 0]
            assert nz.size > 0
            np.testing.assert_allclose(nz, w * module.input_scaling)


def test_create_is_seeded(e1):
    a, b, c = (RCHC.create(e1, _small(s)) for s in (5, 5, 6))
    assert np.array_equal(a.loc.W, b.loc.W) and np.array_equal(a.nav.W_in, b.nav.W_in)
    assert not np.array_equal(a.loc.W, c.loc.W)
    assert not np.array_equal(a.loc.W, a.nav.W)  # the two modules get different streams


def test_untrained_model_is_refused(fresh_e1, tmp_path):
    m = fresh_e1
    with pytest.raises(ConfigError):
        Controller(m, 2)
    with pytest.raises(ConfigError):
        m.predict_rooms(np.zeros((1, 20, 8)))
    with pytest.raises(ConfigError):
        m.save(tmp_path / "m.npz")


def test_one_hot_pm():
    out = one_hot_pm(np.array([[3, 0], [1, 7]]), np.array([1, 3, 5]))
    assert out.shape == (2, 2, 3)
    np.testing.assert_array_equal(out[0, 0], [-1, 1, -1])
    np.testing.assert_array_equal(out[0, 1], [-1, -1, -1])
    np.testing.assert_array_equal(out[1, 0], [1, -1, -1])
    np.testing.assert_array_equal(out[1, 1], [-1, -1, -1])


# ---------------------------------------------------------------- training == closed loop


def _run_controller(model, sensors, goal, steps=None):
    B, T = sensors.shape[:2]
    T = T if steps is None else steps
    ctrl = Controller(model, B)
    cmds = np.empty((B, T, 2))
    rooms = []
    for t in range(T):
        cmds[:, t] = ctrl.act(sensors[:, t], goal[:, t])
        if t % 10 == 9:
            rooms.append(ctrl.predicted_rooms())
        elif t < 9:
            assert not ctrl.predicted_rooms().any()
    return cmds, np.stack(rooms, axis=1)


def test_controller_reproduces_offline_computation(e1_model):
    m = e1_model
    data = record(m.world, 8 * 1_203, n_robots=8, seed=99)  # T = 1203, not a multiple of 10
    S, goal = data.sensors, data.goal
    cmds, rooms = _run_controller(m, S, goal)
    # localization: exactly the offline predictions at the localization samples
    offline_rooms = m.predict_rooms(S)
    assert rooms.shape == offline_rooms.shape == (8, 120, 2)
    np.testing.assert_array_equal(rooms, offline_rooms)
    # navigation: the offline path on held localization outputs at the navigation samples
    loc = m.held_loc(S)
    u = m.nav_inputs(S[:, 4::5], m.nav_rooms(loc[:, 4::5]), goal[:, 4::5])
    assert m.mem is not None and m.trace_inputs == 4  # memory reservoir and trace by default
    X = np.concatenate([m.nav.run(u), m.mem.run(u)], axis=-1)
    y = m.nav_readout.predict(X) * MAX_SPEED
    want = np.clip(y, -MAX_SPEED, MAX_SPEED)
    np.testing.assert_allclose(cmds[:, 4::5], want, rtol=0, atol=1e-8)
    # commands are held between navigation updates, zero before the first one
    assert not cmds[:, :4].any()
    for k in range(1, 5):
        held = cmds[:, 4 + k :: 5]
        np.testing.assert_array_equal(held, cmds[:, 4::5][:, : held.shape[1]])
    assert np.abs(cmds).max() <= MAX_SPEED
    # and it is not trivially constant
    assert np.ptp(cmds[:, 4::5]) > 1.0


def test_controller_features_are_the_refits_states(e1_model, monkeypatch):
    """The states a controller keeps on a drive are those a refit computes for it, to rounding;
    a refit given them runs no reservoir and gets the same readout to rounding."""
    m = e1_model
    data = record(m.world, 4 * 1_203, n_robots=4, seed=98)
    ctrl = Controller(m, 4, keep_features=True)
    assert ctrl.navigation_features().shape == (4, 0, m.nav_features)
    for t in range(data.n_steps):
        ctrl.act(data.sensors[:, t], data.goal[:, t])
    feats = ctrl.navigation_features()
    assert feats.shape == (4, 1_203 // 5, m.nav.n_units + m.mem.n_units)
    loc = m.held_loc(data.sensors)
    u = m.nav_inputs(data.sensors[:, 4::5], m.nav_rooms(loc[:, 4::5]), data.goal[:, 4::5])
    np.testing.assert_allclose(feats, m.nav_states(u), rtol=0, atol=1e-12)

    base, _ = _nav_fit(m, data)
    calls = []
    nav_states = RCHC.nav_states
    monkeypatch.setattr(RCHC, "nav_states", lambda self, u: calls.append(1) or nav_states(self, u))
    fit = RCHC(m.world, m.config, m.loc, m.nav, m.loc_readout, mem=m.mem)
    fit.fit_navigation([data], features={data: feats})
    assert not calls
    np.testing.assert_allclose(fit.nav_readout.W_out, base.W_out, rtol=1e-6, atol=1e-9)
    # the given states are the ones used
    other = RCHC(m.world, m.config, m.loc, m.nav, m.loc_readout, mem=m.mem)
    other.fit_navigation([data], features={data: feats[:, ::-1].copy()})
    assert not np.allclose(other.nav_readout.W_out, base.W_out, atol=1e-3)
    bad = RCHC(m.world, m.config, m.loc, m.nav, m.loc_readout, mem=m.mem)
    with pytest.raises(ConfigError, match=r"navigation features: need shape \(4, 240, 1200\)"):
        bad.fit_navigation([data], features={data: feats[:, 1:]})
    with pytest.raises(ConfigError, match="oracle"):
        bad.fit_navigation([data], oracle=True, features={data: feats})
    with pytest.raises(ConfigError, match="keep_features"):
        Controller(m, 4).navigation_features()


def test_controller_loc_uses_only_every_tenth_reading(e1_model):
    """Readings between localization samples must not affect the predicted rooms."""
    m = e1_model
    data = record(m.world, 4 * 400, n_robots=4, seed=7)
    S = data.sensors.copy()
    _, rooms = _run_controller(m, S, data.goal)
    S2 = S.copy()
    mask = np.ones(S.shape[1], bool)
    mask[9::10] = False
    S2[:, mask] = np.random.default_rng(0).random(S2[:, mask].shape)
    _, rooms2 = _run_controller(m, S2, data.goal)
    np.testing.assert_array_equal(rooms, rooms2)


# ---------------------------------------------------------------- held_loc


def test_held_loc_is_causal_and_held(e1_model, e1_data):
    m = e1_model
    S = e1_data.sensors[:4, :800].copy()
    out = m.held_loc(S)
    R2 = 2 * m.world.n_rooms
    assert out.shape == (4, 800, R2)
    assert not out[:, :9].any()
    after = out[:, 9:]
    assert set(np.unique(after)) <= {-1.0, 1.0}
    # one +1 per group (current, previous)
    assert np.all((after[..., :4] == 1).sum(-1) == 1)
    assert np.all((after[..., 4:] == 1).sum(-1) == 1)
    # held: constant on each block [10 j + 9, 10 j + 18]
    for k in range(1, 10):
        blk = out[:, 9 + k :: 10]
        np.testing.assert_array_equal(blk, out[:, 9::10][:, : blk.shape[1]])
    # the held values are the winner-take-all of the localization outputs
    idx = m.world.room_index(m.predict_rooms(S))
    cur = out[:, 9::10, :4].argmax(-1)
    prev = out[:, 9::10, 4:].argmax(-1)
    np.testing.assert_array_equal(cur, idx[..., 0])
    np.testing.assert_array_equal(prev, idx[..., 1])
    # causality: perturb the readings after t0, nothing at or before t0 changes
    rng = np.random.default_rng(1)
    changed_later = False
    for t0 in (9, 10, 123, 437, 598):
        S2 = S.copy()
        S2[:, t0 + 1 :] = rng.random(S2[:, t0 + 1 :].shape)
        out2 = m.held_loc(S2)
        np.testing.assert_array_equal(out2[:, : t0 + 1], out[:, : t0 + 1])
        changed_later |= not np.array_equal(out2, out)
    assert changed_later  # the perturbation does reach the later outputs


@pytest.mark.parametrize("T", [1, 9, 10, 19, 23])
def test_held_loc_short_sequences(e1_model, e1_data, T):
    out = e1_model.held_loc(e1_data.sensors[:2, :T])
    assert out.shape == (2, T, 8)
    assert not out[:, : min(T, 9)].any()
    if T > 9:
        assert np.all(np.abs(out[:, 9:]) == 1)


# ---------------------------------------------------------------- navigation training


def _nav_fit(model, data):
    m = RCHC(model.world, model.config, model.loc, model.nav, model.loc_readout, mem=model.mem)
    info = m.fit_navigation([data])
    return m.nav_readout, info


def test_fit_navigation_masks_perturbed_steps(e1_model, e1_data):
    data = e1_data
    assert data.perturbed.any() and (~data.perturbed).any()
    base, info = _nav_fit(e1_model, data)
    # count of training samples: unperturbed navigation samples after the washout
    washout = e1_model.config.nav.washout
    assert info["samples"] == int((~data.perturbed[:, 4::5][:, washout:]).sum())

    garbage = data.command.copy()
    garbage[data.perturbed] = np.nan
    ro, _ = _nav_fit(e1_model, dataclasses.replace(data, command=garbage))
    assert np.allclose(ro.W_out, base.W_out) and np.allclose(ro.bias, base.bias)
    garbage[data.perturbed] = 1e6
    ro, _ = _nav_fit(e1_model, dataclasses.replace(data, command=garbage))
    assert np.allclose(ro.W_out, base.W_out) and np.allclose(ro.bias, base.bias)

    changed = data.command.copy()
    sel = ~data.perturbed
    sel[:, :200] = False  # beyond the washout
    changed[sel] = -changed[sel]
    ro, _ = _nav_fit(e1_model, dataclasses.replace(data, command=changed))
    assert not np.allclose(ro.W_out, base.W_out)


def test_fit_navigation_matches_independent_ridge(e1_model, e1_data):
    """Recompute the navigation readout with plain numpy from held_loc inputs."""
    m, data = e1_model, e1_data
    cfg = m.config.nav
    loc = m.held_loc(data.sensors)
    sl = slice(4, None, 5)
    u = m.nav_inputs(data.sensors[:, sl], m.nav_rooms(loc[:, sl]), data.goal[:, sl])
    states = np.concatenate([m.nav.run(u), m.mem.run(u)], axis=-1)
    assert states.shape[-1] == m.nav_readout.n_features == m.nav.n_units + m.mem.n_units
    Y = data.command[:, sl] / MAX_SPEED
    keep = ~data.perturbed[:, sl]
    keep[:, : cfg.washout] = False
    X = states[keep]
    M = np.hstack([X, np.ones((len(X), 1))])
    A = M.T @ M
    A[np.arange(X.shape[1]), np.arange(X.shape[1])] += cfg.ridge
    sol = np.linalg.solve(A, M.T @ Y[keep])
    np.testing.assert_allclose(m.nav_readout.W_out, sol[:-1].T, rtol=1e-6, atol=1e-8)
    np.testing.assert_allclose(m.nav_readout.bias, sol[-1], rtol=1e-6, atol=1e-8)


def test_navigation_fit_adds_only_the_new_data_and_gives_the_fit_from_scratch(e1, monkeypatch):
    """A NavigationFit given more datasets (a recovery round) runs only the new ones; its
    readout is bit-identical to a fit from scratch on them all. Sums of a model whose
    localization was refitted since are refused."""
    from rcnav.rchc.fitting import NavigationFit

    sets = [record(e1, 3_000, n_robots=2, seed=s) for s in (21, 22, 23)]
    model = RCHC.create(e1, _small(5))
    model.fit_localization(sets[:1])
    calls = []
    nav_states = RCHC.nav_states
    monkeypatch.setattr(
        RCHC, "nav_states", lambda self, u: calls.append(len(u)) or nav_states(self, u)
    )
    fit = NavigationFit(model)
    fit.add(sets[:2])
    fit.solve()
    fit.add(sets[2:])
    assert fit.solve() == {"samples": int(fit.accs[0].weight_sum[0])}
    assert len(calls) == 3 and fit.datasets == sets  # 2, then only the third
    fresh = RCHC(e1, model.config, model.loc, model.nav, model.loc_readout, mem=model.mem)
    fresh.fit_navigation(sets)
    assert len(calls) == 6
    np.testing.assert_array_equal(model.nav_readout.W_out, fresh.nav_readout.W_out)
    np.testing.assert_array_equal(model.nav_readout.bias, fresh.nav_readout.bias)
    model.fit_localization(sets[:2])  # other predicted rooms: the sums no longer apply
    with pytest.raises(ConfigError, match="the model changed"):
        fit.add(sets[:1])
    with pytest.raises(ConfigError, match="no dataset added"):
        NavigationFit(model).solve()


def test_fit_localization_targets_and_previous_room_mask(e1_model, e1_data):
    """The localization readout is an independent ridge fit, undefined previous rooms masked."""
    m, data = e1_model, e1_data
    cfg = m.config.loc
    states = m.loc.run(data.sensors[:, 9::10])
    room, prev = data.room[:, 9::10], data.prev_room[:, 9::10]
    ids = m.world.room_ids
    X = states[:, cfg.washout :].reshape(-1, states.shape[-1])
    room, prev = room[:, cfg.washout :].ravel(), prev[:, cfg.washout :].ravel()
    M = np.hstack([X, np.ones((len(X), 1))])
    p = X.shape[1]
    for k in range(8):
        if k < 4:
            rows, y = np.ones(len(X), bool), np.where(room == ids[k], 1.0, -1.0)
        else:
            rows, y = prev > 0, np.where(prev == ids[k - 4], 1.0, -1.0)
        A = M[rows].T @ M[rows]
        A[np.arange(p), np.arange(p)] += cfg.ridge
        sol = np.linalg.solve(A, M[rows].T @ y[rows])
        # 1000 units on 1,600 rows: the weights are less well determined than the fit itself
        np.testing.assert_allclose(m.loc_readout.W_out[k], sol[:-1], rtol=1e-4, atol=1e-5)
        assert m.loc_readout.bias[k] == pytest.approx(sol[-1], rel=1e-4, abs=1e-5)
        np.testing.assert_allclose(m.loc_readout.predict(X)[:, k], M @ sol, rtol=0, atol=1e-6)


# ---------------------------------------------------------------- persistence


def _sequences(data, idx):
    """The sequences idx of a dataset."""
    return Dataset(**{k: a[idx] for k, a in data.arrays().items()}, meta=dict(data.meta))


def _small_members(e1, e1_data, k=2):
    """A small seed-3 model and its next draws, each fitted on its own share of e1_data."""
    h = HierarchyConfig(seed=3)
    h = dataclasses.replace(
        h,
        loc=dataclasses.replace(h.loc, n_units=150),
        nav=dataclasses.replace(h.nav, n_units=60),
        memory=dataclasses.replace(h.memory, n_units=90),
    )
    m0 = RCHC.create(e1, h)
    m0.fit_localization([e1_data])
    members = [m0] + [m0.redraw_navigation(d) for d in range(1, k)]
    parts = [_sequences(e1_data, np.arange(i, e1_data.n_sequences, k)) for i in range(k)]
    for m, part in zip(members, parts, strict=True):
        m.fit_navigation([part])
    return members, parts


def test_navigation_members_side_by_side_are_their_mean(e1, e1_data, tmp_path):
    """The joined model's commands are the mean of its members' (each with its own states and
    readout), its reservoirs those that nav_members draws, and a refit fits each member apart."""
    members, parts = _small_members(e1, e1_data)
    both = RCHC.side_by_side(members)
    assert both.config.nav_members == 2 and both.nav.n_units == 120 and both.mem.n_units == 180
    drawn = RCHC.create(e1, both.config)
    for name in ("W", "W_in", "bias"):
        np.testing.assert_array_equal(getattr(drawn.nav, name), getattr(both.nav, name))
        np.testing.assert_array_equal(getattr(drawn.mem, name), getattr(both.mem, name))
    u = np.random.default_rng(0).standard_normal((3, 40, both.nav.n_inputs))
    y = both.nav_readout.predict(both.nav_states(u))
    mean = sum(m.nav_readout.predict(m.nav_states(u)) for m in members) / 2
    np.testing.assert_allclose(y, mean, rtol=0, atol=1e-12)
    # refitted on the first member's data, each member's readout is that member's fit on it
    m1 = members[1].copy()
    m1.fit_navigation([parts[0]])
    refit = both.copy()
    refit.fit_navigation([parts[0]])
    y = refit.nav_readout.predict(refit.nav_states(u))
    mean = (
        members[0].nav_readout.predict(members[0].nav_states(u))
        + m1.nav_readout.predict(m1.nav_states(u))
    ) / 2
    np.testing.assert_allclose(y, mean, rtol=0, atol=1e-9)
    # saved and loaded: the same actions
    back = RCHC.load(both.save(tmp_path / "both.npz"), e1)
    S, goal = e1_data.sensors[:2, :200], e1_data.goal[:2, :200]
    np.testing.assert_array_equal(
        _run_controller(both, S, goal)[0], _run_controller(back, S, goal)[0]
    )


def test_members_fitted_on_data_of_their_own(e1, e1_data):
    """fit_navigation_members gives the readout of the members fitted apart on their own data,
    side by side, bit for bit; on the same data, that of fit_navigation (to rounding)."""
    members, parts = _small_members(e1, e1_data)
    both = RCHC.side_by_side(members)
    refit = both.copy()
    refit.fit_navigation_members([[p] for p in parts])
    for name in ("W_out", "bias"):
        np.testing.assert_array_equal(
            getattr(refit.nav_readout, name), getattr(both.nav_readout, name)
        )
    same, joint = both.copy(), both.copy()
    same.fit_navigation_members([[parts[0]], [parts[0]]])
    joint.fit_navigation([parts[0]])
    # fit_navigation runs the members' reservoirs stacked, whose input products round as each
    # member's alone on some BLAS kernels and not on others (OpenBLAS's SkylakeX dgemm: 1e-13)
    np.testing.assert_allclose(same.nav_readout.W_out, joint.nav_readout.W_out, rtol=1e-8)
    assert not np.array_equal(same.nav_readout.W_out, refit.nav_readout.W_out)
    # member 0 on parts 0 then 1, member 1 on part 1 then 0
    sets = [[parts[0], parts[1]], [parts[1], parts[0]]]
    fresh = dataclasses.replace(both, info={})
    fresh.fit_navigation_members(sets, oracle=True)
    alone = [m.copy() for m in members]
    for m, s in zip(alone, sets, strict=True):
        m.fit_navigation(s, oracle=True)
    np.testing.assert_array_equal(
        fresh.nav_readout.W_out, RCHC.side_by_side(alone).nav_readout.W_out
    )
    with pytest.raises(ConfigError, match="3 dataset lists for 2 members"):
        both.fit_navigation_members([sets[0]] * 3)


def test_side_by_side_rejects_unfit_members(e1, e1_data):
    members, _ = _small_members(e1, e1_data, k=3)
    with pytest.raises(ConfigError, match="member 1 is not draw 1"):
        RCHC.side_by_side([members[0], members[2]])
    other = members[1].copy()
    other.fit_localization([_sequences(e1_data, np.arange(4))])
    with pytest.raises(ConfigError, match="another localization module"):
        RCHC.side_by_side([members[0], other])
    with pytest.raises(ConfigError, match="nav_members"):
        HierarchyConfig(nav_members=0)


def test_save_load_round_trip(e1, e1_model, e1_data, tmp_path):
    path = e1_model.save(tmp_path / "m.npz")
    assert path == tmp_path / "m.npz" and (tmp_path / "m.json").is_file()
    back = RCHC.load(path, e1)
    for a, b in ((e1_model.loc, back.loc), (e1_model.nav, back.nav), (e1_model.mem, back.mem)):
        for name in ("W", "W_in", "bias"):
            np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
        assert a.config == b.config
    pairs = ((e1_model.loc_readout, back.loc_readout), (e1_model.nav_readout, back.nav_readout))
    for a, b in pairs:
        np.testing.assert_array_equal(a.W_out, b.W_out)
        np.testing.assert_array_equal(a.bias, b.bias)
    assert back.config == e1_model.config
    assert back.info["max_speed"] == e1_model.info["max_speed"]
    S, goal = e1_data.sensors[:4, :300], e1_data.goal[:4, :300]
    c1, r1 = _run_controller(e1_model, S, goal)
    c2, r2 = _run_controller(back, S, goal)
    np.testing.assert_array_equal(c1, c2)
    np.testing.assert_array_equal(r1, r2)


def test_load_into_wrong_world(e1_model, e2, tmp_path):
    path = e1_model.save(tmp_path / "m.npz")
    with pytest.raises(FileFormatError) as ei:
        RCHC.load(path, e2)
    msg = str(ei.value)
    assert "m.npz" in msg and "world" in msg


def test_load_corrupt_or_incomplete(e1, e1_model, tmp_path):
    path = e1_model.save(tmp_path / "m.npz")
    raw = bytearray(path.read_bytes())
    # corrupt npz: flip bytes in the middle
    bad = tmp_path / "bad"
    bad.mkdir()
    e1_model.save(bad / "m.npz")
    mid = len(raw) // 2
    flipped = bytearray(raw)
    flipped[mid : mid + 64] = bytes(x ^ 0xFF for x in raw[mid : mid + 64])
    (bad / "m.npz").write_bytes(bytes(flipped))
    with pytest.raises(FileFormatError, match="m.npz"):
        RCHC.load(bad / "m.npz", e1)
    # truncated npz
    (bad / "m.npz").write_bytes(bytes(raw[:100]))
    with pytest.raises(FileFormatError, match="m.npz"):
        RCHC.load(bad / "m.npz", e1)
    # not a zip at all, with a sidecar whose hash matches (only the npz reader can tell)
    (bad / "m.npz").write_bytes(b"not a zip file" * 10)
    meta = json.loads((bad / "m.json").read_text())
    meta["npz_sha256"] = hashlib.sha256((bad / "m.npz").read_bytes()).hexdigest()
    (bad / "m.json").write_text(json.dumps(meta))
    with pytest.raises(FileFormatError, match="m.npz"):
        RCHC.load(bad / "m.npz", e1)
    # missing json sidecar
    (tmp_path / "m.json").unlink()
    with pytest.raises(FileFormatError, match="m.json"):
        RCHC.load(path, e1)
    # missing npz
    with pytest.raises(FileFormatError, match="nope.npz"):
        RCHC.load(tmp_path / "nope.npz", e1)


def test_load_rejects_other_bundle_format(e1, e1_model, tmp_path):
    """A valid ESN bundle that is not an RC-HC model (wrong 'format') is refused."""
    path = e1_model.save(tmp_path / "m.npz")
    side = tmp_path / "m.json"
    meta = json.loads(side.read_text())
    meta["extra"]["format"] = "something-else"
    write_signed_sidecar(side, meta)
    with pytest.raises(FileFormatError, match="format"):
        RCHC.load(path, e1)


# ---------------------------------------------------------------- localization is learned


def test_two_room_fixture_is_point_symmetric(two_room):
    """conftest's TWO_ROOM_TOML maps onto itself under a 180 degree turn about (50, 25), with room
    1 <-> room 2: the readings at a pose and at its image agree exactly, so its two rooms cannot be
    told apart from the sensors (localization there is at chance, whatever the model)."""
    params = SimParams(two_room)
    rng = np.random.default_rng(0)
    pose = sample_poses(params, np.full(200, 1), rng)
    image = np.column_stack([100.0 - pose[:, 0], 50.0 - pose[:, 1], pose[:, 2] + np.pi])
    assert np.all(two_room.locate(pose[:, :2]) == 1)
    assert np.all(two_room.locate(image[:, :2]) == 2)
    np.testing.assert_allclose(read_sensors(params, pose), read_sensors(params, image), atol=1e-9)


def test_localization_learned_in_two_room_world():
    """A two-room world (rooms of different sizes) is localized > 90 % on a held-out test set."""
    world = parse_world(ASYM_TWO_ROOM_TOML, "two-asym.toml")
    train = record(world, 60_000, n_robots=12, seed=1)
    test = record(world, 16_000, n_robots=4, seed=101)
    model = RCHC.create(world, HierarchyConfig(seed=1))
    model.fit_localization([train])
    acc = localization_accuracy(model, test)
    assert acc["samples"] == 4 * (400 - model.config.loc.washout)
    assert acc["current_accuracy"] > 0.9
    assert acc["previous_accuracy"] > 0.9
    # and not by predicting a constant: both rooms occur and are predicted
    pred = model.predict_rooms(test.sensors)[:, model.config.loc.washout :, 0]
    assert set(np.unique(pred)) == {1, 2}
    # untrained-on-sensors baseline: shuffling the test readings in time breaks it
    rng = np.random.default_rng(0)
    shuffled = dataclasses.replace(test, sensors=test.sensors[:, rng.permutation(test.n_steps)])
    shuffled_acc = localization_accuracy(model, shuffled)["current_accuracy"]
    assert shuffled_acc < acc["current_accuracy"] - 0.1


# ---------------------------------------------------------------- navigation memory reservoir


def test_memory_reservoir_defaults_and_streams(fresh_e1):
    m = fresh_e1
    mem = m.config.memory
    assert mem is not None and mem.d_t == m.config.nav.d_t
    assert m.mem.n_units == mem.n_units and m.mem.n_inputs == m.nav.n_inputs
    assert m.mem.leak_rate == mem.leak_rate < m.nav.leak_rate
    radius = np.max(np.abs(np.linalg.eigvals(m.mem.W)))
    assert radius == pytest.approx(mem.spectral_radius, abs=1e-9)
    assert not np.array_equal(m.mem.W_in, m.nav.W_in)  # its own random stream
    # the memory reservoir's stream does not change the localization or navigation draws
    single = RCHC.create(m.world, HierarchyConfig(memory=None))
    assert single.mem is None
    np.testing.assert_array_equal(single.nav.W, m.nav.W)
    np.testing.assert_array_equal(single.loc.W_in, m.loc.W_in)


def test_memory_d_t_must_match_navigation():
    base = HierarchyConfig()
    with pytest.raises(ConfigError, match="memory.d_t"):
        HierarchyConfig(memory=dataclasses.replace(base.memory, d_t=10))


@pytest.mark.parametrize("field, value", [("ridge", 1.0), ("washout", 50)])
def test_memory_ridge_and_washout_are_refused_not_ignored(field, value):
    """The joint readout uses the navigation's ridge and washout: the memory's own are refused."""
    base = HierarchyConfig()
    with pytest.raises(ConfigError, match=f"memory.{field}: not used.*nav.{field}"):
        HierarchyConfig(memory=dataclasses.replace(base.memory, **{field: value}))
    # the navigation's own are free, and the saved form of the defaults loads
    dataclasses.replace(base, nav=dataclasses.replace(base.nav, **{field: value}))
    assert HierarchyConfig.from_dict(base.to_dict()) == base


def test_room_trace_is_a_leaky_integral_of_the_previous_room(e1_model):
    """nav_rooms appends r(n) = (1 - a) r(n - 1) + a p(n), checked against scipy's lfilter."""
    from scipy.signal import lfilter

    m = e1_model
    a = m.config.room_trace_leak
    assert a == 0.05
    rng = np.random.default_rng(5)
    R = m.world.n_rooms
    loc = np.where(rng.random((3, 200, 2 * R)) < 0.3, 1.0, -1.0)
    out = m.nav_rooms(loc)
    assert out.shape == (3, 200, 3 * R)
    np.testing.assert_array_equal(out[..., : 2 * R], loc)
    want = lfilter([a], [1.0, -(1.0 - a)], loc[..., R:], axis=1)
    np.testing.assert_allclose(out[..., 2 * R :], want, rtol=0, atol=1e-12)
    # the trace of a held code tends to it; without the trace the codes pass unchanged
    held = m.nav_rooms(np.ones((1, 400, 2 * R)))
    np.testing.assert_allclose(held[0, -1, 2 * R :], 1.0, atol=1e-8)
    off = dataclasses.replace(m, config=dataclasses.replace(m.config, room_trace_leak=0.0))
    assert off.trace_inputs == 0 and off.nav_rooms(loc) is loc


@pytest.mark.parametrize("leak", [-0.1, 1.5, float("nan")])
def test_room_trace_leak_is_validated(leak):
    with pytest.raises(ConfigError, match="room_trace_leak"):
        HierarchyConfig(room_trace_leak=leak)


def test_config_saved_before_the_trace_loads_without_it():
    d = HierarchyConfig().to_dict()
    del d["room_trace_leak"]
    assert HierarchyConfig.from_dict(d).room_trace_leak == 0.0


def test_with_dtype_sets_every_reservoir_and_nothing_else(e1):
    base = HierarchyConfig(seed=2)
    h = base.with_dtype("float32")
    assert (h.loc.dtype, h.nav.dtype, h.memory.dtype) == ("float32",) * 3
    back = h.with_dtype("float64")
    assert back == base
    assert HierarchyConfig(memory=None).with_dtype("float32").memory is None
    m = RCHC.create(e1, h)
    assert {m.loc.dtype, m.nav.dtype, m.mem.dtype} == {np.dtype(np.float32)}
    # the weights are the float64 draw's, rounded
    ref = RCHC.create(e1, base)
    np.testing.assert_array_equal(m.mem.W, ref.mem.W.astype(np.float32))
    with pytest.raises(ConfigError, match="dtype"):
        base.with_dtype("float16")


def test_controller_trace_restarts_with_reset(e1_model):
    m = e1_model
    data = record(m.world, 2 * 300, n_robots=2, seed=4)
    ctrl = Controller(m, 2)
    for t in range(300):
        ctrl.act(data.sensors[:, t], data.goal[:, t])
    assert np.abs(ctrl.trace).max() > 0.1
    ctrl.reset(np.array([1]))
    assert not ctrl.trace[1].any() and ctrl.trace[0].any()


def test_config_without_memory_key_loads_as_single_reservoir():
    d = HierarchyConfig().to_dict()
    del d["memory"]
    assert HierarchyConfig.from_dict(d).memory is None
    assert HierarchyConfig.from_dict(HierarchyConfig().to_dict()) == HierarchyConfig()


def test_single_reservoir_model_trains_saves_and_reloads(e1, e1_data, tmp_path):
    m = RCHC.create(e1, HierarchyConfig(seed=3, memory=None))
    m.fit_localization([e1_data])
    m.fit_navigation([e1_data])
    assert m.nav_readout.n_features == m.nav.n_units == 400
    S, goal = e1_data.sensors[:4, :300], e1_data.goal[:4, :300]
    cmds, _ = _run_controller(m, S, goal)
    u = m.nav_inputs(S[:, 4::5], m.nav_rooms(m.held_loc(S)[:, 4::5]), goal[:, 4::5])
    want = np.clip(m.nav_readout.predict(m.nav.run(u)) * MAX_SPEED, -MAX_SPEED, MAX_SPEED)
    np.testing.assert_allclose(cmds[:, 4::5], want, rtol=0, atol=1e-8)
    back = RCHC.load(m.save(tmp_path / "single.npz"), e1)
    assert back.mem is None and back.config.memory is None
    np.testing.assert_array_equal(_run_controller(back, S, goal)[0], cmds)


def test_memory_config_and_modules_must_agree(e1, e1_model, tmp_path):
    path = e1_model.save(tmp_path / "m.npz")
    meta_path = tmp_path / "m.json"
    meta = json.loads(meta_path.read_text())
    meta["extra"]["config"]["memory"] = None  # the file still holds the 'memory' module
    write_signed_sidecar(meta_path, meta)
    with pytest.raises(FileFormatError, match="config.memory"):
        RCHC.load(path, e1)


def test_hand_edited_model_sidecar_is_refused(e1, e1_model, tmp_path):
    """Edits that would change what the saved arrays mean (the localization rate, a reservoir's
    leak, the wheel speed) are refused, naming the sidecar."""
    path = e1_model.save(tmp_path / "m.npz")
    side = tmp_path / "m.json"
    original = side.read_text()
    for edit in (
        lambda m: m["extra"]["config"]["loc"].update(d_t=5),
        lambda m: m["modules"]["localization"]["reservoir"].update(leak_rate=0.5),
        lambda m: m["extra"]["info"].update(max_speed=0.0),
    ):
        meta = json.loads(original)
        edit(meta)
        side.write_text(json.dumps(meta))
        with pytest.raises(FileFormatError, match=r"m\.json: .*'meta_sha256'"):
            RCHC.load(path, e1)
    side.write_text(original)
    RCHC.load(path, e1)


@pytest.mark.parametrize(
    "field, edit",
    [
        ("'info.max_speed'", lambda m: m["extra"]["info"].update(max_speed=0.0)),
        ("'info.max_speed'", lambda m: m["extra"]["info"].update(max_speed="fast")),
        ("'info.max_speed'", lambda m: m["extra"].update(info=[1])),
        ("'config' is invalid", lambda m: m["extra"].update(config="abc")),
        ("'world' must be a JSON object", lambda m: m["extra"].update(world="e1")),
    ],
)
def test_crafted_model_sidecar_fields_are_checked(e1, e1_model, tmp_path, field, edit):
    """A sidecar whose hash was made to match (not a hand edit) still has its fields checked."""
    path = e1_model.save(tmp_path / "m.npz")
    side = tmp_path / "m.json"
    meta = json.loads(side.read_text())
    edit(meta)
    write_signed_sidecar(side, meta)
    with pytest.raises(FileFormatError, match=re.escape(field)):
        RCHC.load(path, e1)


def test_default_memory_reservoir_is_sparse_and_the_papers_modules_dense(e1):
    """The memory reservoir's W has about 5 % non-zero entries and runs as a sparse matrix; the
    localization and navigation reservoirs keep Table I's dense W."""
    m = RCHC.create(e1, HierarchyConfig(seed=2))
    nz = np.count_nonzero(m.mem.W) / m.mem.W.size
    assert m.config.memory.connectivity == 0.05 and abs(nz - 0.05) < 0.003
    assert m.mem._csr is not None
    for res in (m.loc, m.nav):
        assert np.count_nonzero(res.W) == res.W.size and res._csr is None


def test_without_the_previous_room_the_navigation_never_reads_it(e1, e1_data, e1_model):
    """`previous_room_input=False`: the previous room's code and its trace are zero among the
    navigation inputs, offline and in the controller alike, so changing the (true) previous room
    changes no command; with it (the default) it does."""
    m = RCHC.create(e1, HierarchyConfig(seed=3, previous_room_input=False))
    m.fit_localization([e1_data])
    m.fit_navigation([e1_data])
    R = e1.n_rooms
    rooms = m.nav_rooms(m.held_loc(e1_data.sensors[:2, :500])[:, 4::5])
    assert not rooms[..., R:].any() and rooms[..., :R].any()
    # the controller computes the offline path (as for the default model)
    data = record(e1, 4 * 300, n_robots=4, seed=98)
    cmds, _ = _run_controller(m, data.sensors, data.goal)
    u = m.nav_inputs(
        data.sensors[:, 4::5], m.nav_rooms(m.held_loc(data.sensors)[:, 4::5]), data.goal[:, 4::5]
    )
    X = np.concatenate([m.nav.run(u), m.mem.run(u)], axis=-1)
    want = np.clip(m.nav_readout.predict(X) * MAX_SPEED, -MAX_SPEED, MAX_SPEED)
    np.testing.assert_allclose(cmds[:, 4::5], want, rtol=0, atol=1e-8)

    def oracle_commands(model, previous):
        ctrl = Controller(model, 1, oracle=True)
        true = np.array([[1, previous]])
        return np.array([ctrl.act(data.sensors[:1, t], data.goal[:1, t], true) for t in range(60)])

    np.testing.assert_array_equal(oracle_commands(m, 2), oracle_commands(m, 4))
    assert not np.array_equal(oracle_commands(e1_model, 2), oracle_commands(e1_model, 4))
    with pytest.raises(ConfigError, match="previous_room_input"):
        HierarchyConfig(previous_room_input=1)
