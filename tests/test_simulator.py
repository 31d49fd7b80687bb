"""The batched simulator: walls, sensors, kinematics, determinism, labels, batching, bad input."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from independent import seg_dist, wall_segments

from rcnav.env.robot import RobotParams, SensorParams
from rcnav.env.simulator import (
    SimParams,
    Simulator,
    initial_state,
    read_sensors,
    sample_poses,
    step,
    step_inplace,
)
from rcnav.env.world import load_world, parse_world
from rcnav.errors import ConfigError, WorldError

ROBOT = RobotParams()
QUIET = SensorParams(noise=False)
#: The contact solver reverts any step that would leave the body more than 1e-10 cm in a wall.
KERNEL_TOL = 1e-9


# --------------------------------------------------------------------------- independent helpers


def wrap(a):
    return np.angle(np.exp(1j * np.asarray(a)))


def box_world_toml(w: float, h: float, walls: list[list[list[float]]] = (), door_y=None) -> str:
    """A w x h box split into two goal rooms at x = w/2 (a wall with a 30 cm doorway when door_y is
    given, no wall otherwise), plus extra free-standing walls."""
    xm = w / 2
    dy = h / 2 if door_y is None else door_y
    lines = ['name = "box"', f"size = [{w!r}, {h!r}]", ""]
    all_walls = list(walls)
    if door_y is not None:
        all_walls += [[[xm, 0.0], [xm, door_y - 15.0]], [[xm, door_y + 15.0], [xm, h]]]
    for pts in all_walls:
        lines += ["[[walls]]", f"points = {[[float(x), float(y)] for x, y in pts]!r}"]
    lines += [
        "[[rooms]]",
        "id = 1",
        f"polygon = [[0.0, 0.0], [{xm!r}, 0.0], [{xm!r}, {h!r}], [0.0, {h!r}]]",
        "goal = true",
        "[[rooms]]",
        "id = 2",
        f"polygon = [[{xm!r}, 0.0], [{w!r}, 0.0], [{w!r}, {h!r}], [{xm!r}, {h!r}]]",
        "goal = true",
        "[[doors]]",
        "rooms = [1, 2]",
        f"center = [{xm!r}, {dy!r}]",
    ]
    return "\n".join(lines) + "\n"


SQUARE = parse_world(box_world_toml(200.0, 200.0), "square")
OPEN = parse_world(box_world_toml(600.0, 600.0), "open")


def analytic_ray(x: float, y: float, a: float, w: float, h: float) -> float:
    """Distance from (x, y) along angle a to the walls of the box [0, w] x [0, h]."""
    c, s = math.cos(a), math.sin(a)
    ts = []
    if c > 1e-15:
        ts.append((w - x) / c)
    elif c < -1e-15:
        ts.append(-x / c)
    if s > 1e-15:
        ts.append((h - y) / s)
    elif s < -1e-15:
        ts.append(-y / s)
    return min(ts)


def run_commands(world, pose, commands, sensors=QUIET, robot=None, seed=0):
    sim = Simulator(world, n_robots=len(pose), sensors=sensors, robot=robot, seed=seed)
    sim.reset(pose=np.asarray(pose, dtype=float))
    poses, reads = [], []
    for c in commands:
        reads.append(sim.step(np.asarray(c, dtype=float)))
        poses.append(sim.state.pose.copy())
    return sim, np.array(poses), np.array(reads)


# --------------------------------------------------------------------------- walls


@st.composite
def cluttered_worlds(draw):
    w = draw(st.floats(100.0, 200.0))
    h = draw(st.floats(60.0, 150.0))
    door_y = draw(st.floats(25.0, h - 25.0))
    door = np.array([w / 2, door_y])
    n = draw(st.integers(0, 5))
    walls = []
    for _ in range(n):
        pts = [
            [draw(st.floats(1.0, w - 1.0)), draw(st.floats(1.0, h - 1.0))]
            for _ in range(draw(st.integers(2, 3)))
        ]
        arr = np.array(pts)
        if np.any(np.hypot(*np.diff(arr, axis=0).T) < 1.0):
            continue
        segs = np.hstack([arr[:-1], arr[1:]])
        if seg_dist(door, segs).min() < 8.0:
            continue
        try:  # (a wall that cuts a pocket off its room makes no valid world)
            parse_world(box_world_toml(w, h, [*walls, pts], door_y), "cluttered")
        except WorldError:
            continue
        walls.append(pts)
    return parse_world(box_world_toml(w, h, walls, door_y), "cluttered")


@settings(max_examples=12)
@given(cluttered_worlds(), st.integers(0, 2**32 - 1))
def test_no_wall_penetration_random_worlds(world, seed):
    rng = np.random.default_rng(seed)
    segs = wall_segments(world)
    r = ROBOT.radius
    # start poses: random free points (own clearance check), at most 8 robots
    cand = rng.uniform([0, 0], world.size, size=(4000, 2))
    cand = cand[(seg_dist(cand, segs).min(1) > r + 0.5) & (world.locate(cand) > 0)]
    if len(cand) == 0:
        return
    B = min(8, len(cand))
    pose = np.column_stack([cand[:B], rng.uniform(-np.pi, np.pi, B)])
    noisy = SensorParams(table=tuple((d, v, 0.5) for d, v, _ in SensorParams().table))
    sim = Simulator(world, n_robots=B, sensors=noisy, seed=seed)
    sim.reset(pose=pose)
    cmd = np.zeros((B, 2))
    hold = np.zeros(B, dtype=int)
    kinds = np.array(
        [
            [300, 300],
            [-300, -300],
            [1000, 1000],
            [300, 150],
            [-200, 300],
            [300, -300],
            [5000, 4000],
        ],
        dtype=float,
    )
    for _ in range(600):
        renew = hold <= 0
        k = renew.sum()
        if k:
            pick = rng.integers(0, len(kinds) + 1, size=k)
            new = np.where(
                (pick < len(kinds))[:, None],
                kinds[np.minimum(pick, len(kinds) - 1)],
                rng.uniform(-600, 600, size=(k, 2)),
            )
            cmd[renew] = new
            hold[renew] = rng.integers(5, 120, size=k)
        hold -= 1
        readings = sim.step(cmd)
        d = seg_dist(sim.state.pose[:, :2], segs).min(1)
        assert np.all(d >= r - KERNEL_TOL), (d.min(), sim.state.pose[np.argmin(d)])
        assert np.all((readings >= 0.0) & (readings <= 1.0))
        assert np.all(np.isfinite(sim.state.pose))


def test_wedge_corner_penetration_below_1e_9():
    text = box_world_toml(100.0, 66.0, [[[45.0, 6.0], [1.0, 10.4]]], 41.0)
    world = parse_world(text, "wedge")
    segs = wall_segments(world)
    sim = Simulator(world, n_robots=1, sensors=QUIET)
    sim.reset(pose=np.array([[40.0, 20.0, -5 * math.pi / 12]]))
    worst = np.inf
    for _ in range(300):
        sim.step(np.array([[300.0, 300.0]]))
        worst = min(worst, seg_dist(sim.state.pose[:, :2], segs).min())
    assert worst >= ROBOT.radius - KERNEL_TOL  # within what the solver accepts ...
    assert worst >= ROBOT.radius - 1e-9  # ... but not within the stated bound


@pytest.mark.parametrize("name", ["e1", "e2"])
def test_no_wall_penetration_builtin_worlds(name):
    world = load_world(name)
    segs = wall_segments(world)
    sim = Simulator(world, n_robots=16, seed=3)
    sim.reset()
    rng = np.random.default_rng(5)
    cmd = rng.uniform(-300, 300, size=(16, 2))
    for t in range(1500):
        if t % 60 == 0:
            cmd = np.where(rng.random((16, 1)) < 0.5, 300.0, rng.uniform(-400, 400, size=(16, 2)))
        readings = sim.step(cmd)
        d = seg_dist(sim.state.pose[:, :2], segs).min(1)
        assert np.all(d >= ROBOT.radius - 1e-9)
        assert np.all((readings >= 0.0) & (readings <= 1.0))
    assert sim.state.collisions.sum() > 0  # the straight drives did hit walls


# --------------------------------------------------------------------------- sensors


@settings(max_examples=40)
@given(st.floats(5.1, 194.9), st.floats(5.1, 194.9), st.floats(-math.pi, math.pi))
def test_single_ray_readings_match_analytic_square(x, y, th):
    sensors = SensorParams(n_rays=1, noise=False)
    params = SimParams(SQUARE, sensors=sensors)
    got = read_sensors(params, np.array([x, y, th]))[0]
    w, h = SQUARE.size
    dist = [
        analytic_ray(x, y, th + math.radians(a), w, h) - ROBOT.radius for a in sensors.angles_deg
    ]
    expected = sensors.response(np.clip(dist, 0.0, None))
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-9)


@settings(max_examples=40)
@given(st.floats(5.1, 194.9), st.floats(5.1, 194.9), st.floats(-math.pi, math.pi))
def test_three_ray_readings_are_mean_of_sub_rays(x, y, th):
    sensors = SensorParams(n_rays=3, aperture_deg=10.0, noise=False)
    params = SimParams(SQUARE, sensors=sensors)
    got = read_sensors(params, np.array([x, y, th]))[0]
    w, h = SQUARE.size
    expected = []
    for a in sensors.angles_deg:
        subs = [
            analytic_ray(x, y, th + math.radians(a + off), w, h) - ROBOT.radius
            for off in (-5.0, 0.0, 5.0)
        ]
        expected.append(np.mean(sensors.response(np.clip(subs, 0.0, None))))
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-9)


def test_reading_response_curve_points():
    # facing a wall head-on with the front sensors at 0 degrees: distance is exact
    sensors = SensorParams(angles_deg=(0.0, 180.0, 90.0), n_rays=1, noise=False)
    params = SimParams(SQUARE, sensors=sensors)
    for gap in (0.0, 2.0, 5.0, 10.0, 20.0, 40.0, 79.0, 85.0):
        x = 200.0 - ROBOT.radius - gap
        got = read_sensors(params, np.array([x, 100.0, 0.0]))[0, 0]
        want = 1.0 if gap <= 5.0 else max(0.0, (1 / gap - 1 / 80) / (1 / 5 - 1 / 80))
        assert got == pytest.approx(want, abs=2e-3), gap  # table is piecewise linear in 1/d
    # strictly decreasing with distance inside the working range
    xs = 200.0 - ROBOT.radius - np.linspace(5.0, 79.0, 50)
    vals = read_sensors(params, np.column_stack([xs, np.full(50, 100.0), np.zeros(50)]))[:, 0]
    assert np.all(np.diff(vals) < 0)


def test_noise_is_relative_gaussian_and_clipped():
    sensors = SensorParams(n_rays=1)  # 3 % relative noise
    world = load_world("e1")
    pose = np.array([[20.0, 20.0, 0.3]])
    clean = read_sensors(SimParams(world, sensors=SensorParams(n_rays=1, noise=False)), pose)[0]
    sim = Simulator(world, n_robots=1, sensors=sensors, seed=11)
    sim.reset(pose=pose)
    samples = np.array([sim.observe()[0] for _ in range(3000)])
    assert np.all((samples >= 0) & (samples <= 1))
    mid = (clean > 0.05) & (clean < 0.8)
    assert mid.any()
    np.testing.assert_allclose(samples.mean(0)[mid], clean[mid], rtol=0.01)
    np.testing.assert_allclose(samples.std(0)[mid], 0.03 * clean[mid], rtol=0.12)
    far = clean == 0
    np.testing.assert_array_equal(samples[:, far], 0.0)


# --------------------------------------------------------------------------- kinematics


V_PER_STEP = 2 * math.pi * ROBOT.wheel_radius / 1000  # cm per motor step


@settings(max_examples=30)
@given(st.floats(-300, 300), st.floats(-math.pi, math.pi), st.integers(1, 300))
def test_straight_motion(speed, th, n):
    start = np.array([[300.0, 300.0, th]])
    _, poses, _ = run_commands(OPEN, start, [[[speed, speed]]] * n)
    dist = speed * V_PER_STEP * ROBOT.dt * n
    np.testing.assert_allclose(
        poses[-1, 0, :2], [300 + dist * math.cos(th), 300 + dist * math.sin(th)], atol=1e-9
    )
    assert abs(wrap(poses[-1, 0, 2] - th)) < 1e-12
    # every step advances by the same amount
    steps = np.diff(np.vstack([start[:, :2], poses[:, 0, :2]]), axis=0)
    np.testing.assert_allclose(np.hypot(*steps.T), abs(speed) * V_PER_STEP * ROBOT.dt, atol=1e-9)


@settings(max_examples=30)
@given(st.floats(-300, 300), st.floats(-math.pi, math.pi), st.integers(1, 300))
def test_turn_in_place(speed, th, n):
    start = np.array([[300.0, 300.0, th]])
    _, poses, _ = run_commands(OPEN, start, [[[-speed, speed]]] * n)
    rate = 2 * speed * V_PER_STEP / ROBOT.axle
    np.testing.assert_allclose(poses[:, 0, :2], 300.0, atol=1e-9)
    assert abs(wrap(poses[-1, 0, 2] - (th + rate * ROBOT.dt * n))) < 1e-9
    assert np.all(np.abs(poses[:, 0, 2]) <= math.pi)


@settings(max_examples=30)
@given(
    st.floats(-300, 300), st.floats(-300, 300), st.floats(-math.pi, math.pi), st.integers(1, 200)
)
def test_arc_motion(sl, sr, th, n):
    start = np.array([[300.0, 300.0, th]])
    _, poses, _ = run_commands(OPEN, start, [[[sl, sr]]] * n)
    vl, vr = sl * V_PER_STEP, sr * V_PER_STEP
    v, w = (vl + vr) / 2, (vr - vl) / ROBOT.axle
    T = n * ROBOT.dt
    if abs(w) > 1e-6:
        x = 300 + v / w * (math.sin(th + w * T) - math.sin(th))
        y = 300 - v / w * (math.cos(th + w * T) - math.cos(th))
    else:
        x = 300 + v * T * math.cos(th + w * T / 2)
        y = 300 + v * T * math.sin(th + w * T / 2)
    np.testing.assert_allclose(poses[-1, 0, :2], [x, y], atol=1e-6)
    assert abs(wrap(poses[-1, 0, 2] - (th + w * T))) < 1e-9


def test_arc_radius_is_exact():
    # left wheel 100, right 300 steps/s: circle of radius axle/2 * (vr + vl) / (vr - vl)
    start = np.array([[300.0, 300.0, 0.0]])
    _, poses, _ = run_commands(OPEN, start, [[[100.0, 300.0]]] * 500)
    R = ROBOT.axle / 2 * (300 + 100) / (300 - 100)
    centre = np.array([300.0, 300.0 + R])  # turning left from heading 0
    np.testing.assert_allclose(np.hypot(*(poses[:, 0, :2] - centre).T), R, atol=1e-9)


def test_commands_are_clipped():
    start = np.array([[300.0, 300.0, 0.4], [300.0, 300.0, -1.0], [300.0, 300.0, 2.0]])
    big = [[[1000.0, 1000.0], [-5000.0, 200.0], [301.0, -1e9]]] * 50
    capped = [[[300.0, 300.0], [-300.0, 200.0], [300.0, -300.0]]] * 50
    _, p_big, r_big = run_commands(OPEN, start, big)
    _, p_cap, r_cap = run_commands(OPEN, start, capped)
    np.testing.assert_array_equal(p_big, p_cap)
    np.testing.assert_array_equal(r_big, r_cap)
    top = 300 * V_PER_STEP * ROBOT.dt * 50
    assert np.hypot(*(p_big[-1, 0, :2] - 300.0)) == pytest.approx(top)
    assert top == pytest.approx(3.77 * 0.032 * 50, rel=1e-3)


def test_pure_step_leaves_state_untouched():
    world = load_world("e1")
    params = SimParams(world, sensors=QUIET)
    s0 = initial_state(params, np.array([[27.5, 80.0, -1.0], [80.0, 20.0, 0.0]]))
    before = s0.copy()
    cmd = np.array([[300.0, 250.0], [-100.0, 300.0]])
    s1, r1 = step(params, s0, cmd, np.zeros((2, 8)))
    for f in ("pose", "room", "prev_room", "collisions", "in_contact"):
        np.testing.assert_array_equal(getattr(s0, f), getattr(before, f))
    s2 = before.copy()
    out = np.empty((2, 8))
    step_inplace(params, s2, cmd, np.zeros((2, 8)), out)
    np.testing.assert_array_equal(s1.pose, s2.pose)
    np.testing.assert_array_equal(r1, out)
    assert not np.array_equal(s1.pose, s0.pose)
    np.testing.assert_array_equal(r1, read_sensors(params, s1.pose))


# --------------------------------------------------------------------------- determinism


def _random_run(world, seed, pose=None, sensors=None, n=200, cmd_seed=99):
    sim = Simulator(world, n_robots=4, seed=seed, sensors=sensors)
    first = sim.reset(pose=pose)
    rng = np.random.default_rng(cmd_seed)
    poses, reads = [sim.state.pose.copy()], [first]
    for _ in range(n):
        reads.append(sim.step(rng.uniform(-300, 300, size=(4, 2))))
        poses.append(sim.state.pose.copy())
    return np.array(poses), np.array(reads), sim.state


@pytest.mark.parametrize("name", ["e1", "e2"])
def test_same_seed_is_bit_identical(name):
    world = load_world(name)
    p1, r1, s1 = _random_run(world, seed=42)
    p2, r2, s2 = _random_run(world, seed=42)
    assert np.array_equal(p1, p2)
    assert np.array_equal(r1, r2)
    assert np.array_equal(s1.room, s2.room) and np.array_equal(s1.prev_room, s2.prev_room)
    assert np.array_equal(s1.collisions, s2.collisions)


def test_different_seeds_give_different_noise_not_motion():
    world = load_world("e1")
    pose = np.array([[27.5, 100.0, 0.0], [80.0, 70.0, 1.0], [140.0, 120.0, 2.0], [80.0, 20.0, 3.0]])
    p1, r1, _ = _random_run(world, seed=1, pose=pose)
    p2, r2, _ = _random_run(world, seed=2, pose=pose)
    assert np.array_equal(p1, p2)  # noise only affects readings
    assert not np.array_equal(r1, r2)
    assert np.mean(r1 != r2) > 0.3
    # the difference is noise-sized: a few percent of the reading
    assert np.max(np.abs(r1 - r2)) < 0.5
    # and seed-independent without noise
    q1, s1, _ = _random_run(world, seed=1, pose=pose, sensors=QUIET)
    q2, s2, _ = _random_run(world, seed=2, pose=pose, sensors=QUIET)
    assert np.array_equal(s1, s2) and np.array_equal(q1, p1)


def test_reset_random_poses_depend_on_seed():
    world = load_world("e2")
    a = Simulator(world, n_robots=5, seed=0)
    b = Simulator(world, n_robots=5, seed=0)
    c = Simulator(world, n_robots=5, seed=1)
    a.reset(), b.reset(), c.reset()
    assert np.array_equal(a.state.pose, b.state.pose)
    assert not np.array_equal(a.state.pose, c.state.pose)
    assert set(a.state.room.tolist()) <= set(world.goal_rooms.tolist())


# --------------------------------------------------------------------------- collisions, rooms


def test_drive_into_wall_stops_and_counts_once():
    world = load_world("e1")
    start = np.array([[80.0, 20.0, -math.pi / 2]])
    sim, poses, _ = run_commands(world, start, [[[300.0, 300.0]]] * 300)
    assert sim.state.collisions[0] == 1
    assert bool(sim.state.in_contact[0])
    assert np.all(poses[:, 0, 1] >= ROBOT.radius - 1e-9)
    assert poses[-1, 0, 1] == pytest.approx(ROBOT.radius, abs=1e-6)
    np.testing.assert_allclose(poses[:, 0, 0], 80.0, atol=1e-9)  # head-on: no slide
    # back off, then hit again: a second collision
    for _ in range(40):
        sim.step(np.array([[-300.0, -300.0]]))
    assert not sim.state.in_contact[0]
    for _ in range(60):
        sim.step(np.array([[300.0, 300.0]]))
    assert sim.state.collisions[0] == 2


def test_oblique_contact_slides_along_wall():
    world = load_world("e1")
    start = np.array([[80.0, 8.0, -math.pi / 2 + 0.5]])  # down and to the right
    sim, poses, _ = run_commands(world, start, [[[300.0, 300.0]]] * 200)
    assert sim.state.collisions[0] >= 1
    assert np.all(poses[:, 0, 1] >= ROBOT.radius - 1e-9)
    assert poses[-1, 0, 1] == pytest.approx(ROBOT.radius, abs=1e-6)
    # it kept moving right along the wall, at most at full speed
    assert poses[-1, 0, 0] - 80.0 > 5.0
    steps = np.hypot(*np.diff(poses[:, 0, :2], axis=0).T)
    assert np.all(steps <= 300 * V_PER_STEP * ROBOT.dt + 1e-9)


def test_no_collisions_in_open_space():
    rng = np.random.default_rng(0)
    start = np.column_stack([np.full(6, 300.0), np.full(6, 300.0), rng.uniform(-3, 3, 6)])
    cmds = [rng.uniform(-300, 300, size=(6, 2))] * 400
    sim, poses, _ = run_commands(OPEN, start, cmds)
    assert np.all(sim.state.collisions == 0)
    assert not sim.state.in_contact.any()
    e2 = load_world("e2")
    sim, _, _ = run_commands(e2, np.array([[150.0, 150.0, 0.3]]), [[[300.0, 300.0]]] * 200)
    assert sim.state.collisions[0] == 0 and sim.state.room[0] == 5


def test_room_labels_through_a_door():
    world = load_world("e1")
    sim = Simulator(world, n_robots=1, sensors=QUIET)
    sim.reset(pose=np.array([[27.5, 80.0, -math.pi / 2]]))
    assert sim.state.room[0] == 1 and sim.state.prev_room[0] == 0
    changed_at = None
    for t in range(450):
        sim.step(np.array([[300.0, 300.0]]))
        y = sim.state.pose[0, 1]
        if y > 45.0:
            assert sim.state.room[0] == 1 and sim.state.prev_room[0] == 0
        elif changed_at is None:
            changed_at = t
        if y < 45.0:
            assert sim.state.room[0] == 4 and sim.state.prev_room[0] == 1
    assert changed_at is not None
    assert sim.state.pose[0, 1] < 30.0
    assert sim.state.collisions[0] == 0  # the doorway is wide enough
    # teleport (kidnapping) relabels
    sim.teleport(np.array([0]), np.array([[140.0, 120.0, 0.0]]))
    assert sim.state.room[0] == 3 and sim.state.prev_room[0] == 4
    np.testing.assert_array_equal(sim.state.pose[0], [140.0, 120.0, 0.0])
    sim.teleport(np.array([0]), np.array([[130.0, 130.0, 1.0]]))  # same room: labels kept
    assert sim.state.room[0] == 3 and sim.state.prev_room[0] == 4
    # and a later crossing updates both labels again
    sim.teleport(np.array([0]), np.array([[82.5, 30.0, math.pi / 2]]))
    assert sim.state.room[0] == 4 and sim.state.prev_room[0] == 3
    for _ in range(200):
        sim.step(np.array([[300.0, 300.0]]))
    assert sim.state.room[0] == 2 and sim.state.prev_room[0] == 4


def test_labels_agree_with_locate():
    world = load_world("e2")
    sim = Simulator(world, n_robots=12, seed=8, sensors=QUIET)
    sim.reset()
    rng = np.random.default_rng(1)
    prev = sim.state.room.copy()
    for t in range(800):
        if t % 50 == 0:
            cmd = rng.uniform(-300, 300, size=(12, 2))
        sim.step(cmd)
        loc = world.locate(sim.state.pose[:, :2])
        inside = loc > 0
        np.testing.assert_array_equal(sim.state.room[inside], loc[inside])
        moved = sim.state.room != prev
        np.testing.assert_array_equal(sim.state.prev_room[moved], prev[moved])
        prev = sim.state.room.copy()


# --------------------------------------------------------------------------- batching


@pytest.mark.parametrize("name", ["e1", "e2"])
def test_batch_equals_single(name):
    world = load_world(name)
    params = SimParams(world)
    rng = np.random.default_rng(4)
    B = 6
    rooms = rng.choice(world.room_ids, size=B)
    pose = sample_poses(params, rooms, rng)
    cmds = rng.uniform(-350, 350, size=(300, B, 2))
    cmds[:, :2] = 300.0  # two robots drive straight into walls
    _, p_all, r_all = run_commands(world, pose, cmds)
    for b in range(B):
        sim, p_one, r_one = run_commands(world, pose[b : b + 1], cmds[:, b : b + 1])
        assert np.array_equal(p_one[:, 0], p_all[:, b])
        assert np.array_equal(r_one[:, 0], r_all[:, b])


def test_sample_poses_are_free_and_in_room():
    world = load_world("e1")
    params = SimParams(world)
    rng = np.random.default_rng(0)
    rooms = np.repeat(world.room_ids, 25)
    pose = sample_poses(params, rooms, rng, margin=3.0)
    assert pose.shape == (len(rooms), 3)
    np.testing.assert_array_equal(world.locate(pose[:, :2]), rooms)
    assert seg_dist(pose[:, :2], wall_segments(world)).min() > ROBOT.radius + 3.0
    assert np.all(np.abs(pose[:, 2]) <= math.pi)


# --------------------------------------------------------------------------- bad input


def test_bad_inputs_raise_config_error():
    world = load_world("e1")
    params = SimParams(world)
    with pytest.raises(ConfigError, match=r"pose\[0\]"):
        initial_state(params, np.array([[10.0, 47.0, 0.0]]))  # 2 cm from the corridor wall
    with pytest.raises(ConfigError, match=r"pose\[1\]"):
        initial_state(params, np.array([[27.5, 100.0, 0.0], [2.0, 100.0, 0.0]]))
    with pytest.raises(ConfigError):
        initial_state(params, np.array([[-20.0, -20.0, 0.0]]))  # outside every room
    for n in (0, -1, 1.5, "2"):
        with pytest.raises(ConfigError, match="n_robots"):
            Simulator(world, n_robots=n)
    sim = Simulator(world, n_robots=2)
    sim.reset()
    for bad in (np.zeros((3, 2)), np.zeros(2), np.zeros((2, 3)), [[0.0, 0.0]]):
        with pytest.raises(ConfigError, match="commands"):
            sim.step(bad)
    with pytest.raises(ConfigError, match="commands"):
        step(params, sim.state, np.zeros((1, 2)), np.zeros((2, 8)))
    with pytest.raises(ConfigError, match="pose"):
        sim.reset(pose=np.array([[27.5, 100.0, 0.0]]))
    with pytest.raises(ConfigError):
        sim.reset(pose=np.array([[27.5, 100.0, 0.0], [55.0, 100.0, 0.0]]))  # on a wall
    with pytest.raises(ConfigError):
        sim.teleport(np.array([1]), np.array([[55.0, 100.0, 0.0]]))
    with pytest.raises(RuntimeError):
        Simulator(world).step(np.zeros((1, 2)))
