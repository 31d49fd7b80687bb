"""Obstacles: rays, contacts, motion, robots as obstacles, world files, random discs, figures."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from independent import seg_dist, wall_segments

from rcnav.cli import main
from rcnav.env.geometry import ray_shape
from rcnav.env.obstacles import MIN_DOOR_DISTANCE, Obstacle, random_discs
from rcnav.env.robot import RobotParams, SensorParams
from rcnav.env.simulator import SimParams, Simulator, read_sensors, sample_poses
from rcnav.env.world import load_world, parse_world
from rcnav.errors import ConfigError, WorldError

R = RobotParams().radius
QUIET = SensorParams(noise=False)
#: one ray a sensor, every 45 degrees
RAYS = SensorParams(
    noise=False, n_rays=1, angles_deg=(0.0, 45.0, 90.0, 135.0, 180.0, -135.0, -90.0, -45.0)
)

OPEN_TOML = """\
name = "open"
size = [600.0, 600.0]
[[rooms]]
id = 1
polygon = [[0.0, 0.0], [300.0, 0.0], [300.0, 600.0], [0.0, 600.0]]
goal = true
[[rooms]]
id = 2
polygon = [[300.0, 0.0], [600.0, 0.0], [600.0, 600.0], [300.0, 600.0]]
goal = true
[[doors]]
rooms = [1, 2]
center = [300.0, 300.0]
"""
OPEN = parse_world(OPEN_TOML, "open")


# --------------------------------------------------------------------------- independent helpers


def ray_disc(p, a, c, r):
    """Distance from p along angle a to the circle (c, r), by the quadratic; inf on a miss."""
    d = np.array([math.cos(a), math.sin(a)])
    f = np.asarray(p, float) - np.asarray(c, float)
    b, cc = f @ d, f @ f - r * r
    disc = b * b - cc
    if disc < 0:
        return math.inf
    t = -b - math.sqrt(disc)
    return t if t >= 0 else math.inf


def ray_box(p, a, c, size):
    """Distance from p along angle a to an axis-aligned box, by the slab method; inf on a miss."""
    d = np.array([math.cos(a), math.sin(a)])
    lo = np.asarray(c, float) - np.asarray(size, float) / 2
    hi = lo + np.asarray(size, float)
    t0, t1 = -math.inf, math.inf
    for k in range(2):
        if abs(d[k]) < 1e-15:
            if not lo[k] <= p[k] <= hi[k]:
                return math.inf
            continue
        ta, tb = sorted(((lo[k] - p[k]) / d[k], (hi[k] - p[k]) / d[k]))
        t0, t1 = max(t0, ta), min(t1, tb)
    return t0 if t0 <= t1 and t0 >= 0 else math.inf


def drive(world, pose, commands, sensors=QUIET, seed=0, **kw):
    """Poses (T, B, 3), readings (T, B, 8) and the simulator after the commands (T, B, 2)."""
    sim = Simulator(world, n_robots=len(pose), sensors=sensors, seed=seed, **kw)
    sim.reset(pose=np.asarray(pose, dtype=float))
    poses, reads, obs = [], [], []
    for c in commands:
        reads.append(sim.step(np.asarray(c, dtype=float)))
        poses.append(sim.state.pose.copy())
        obs.append(sim.state.obstacles.copy())
    return sim, np.array(poses), np.array(reads), np.array(obs)


# --------------------------------------------------------------------------- rays


@settings(max_examples=60)
@given(
    st.floats(-math.pi, math.pi),
    st.floats(0.0, 70.0),
    st.floats(2.0, 10.0),
    st.floats(-0.3, 0.3),
    st.sampled_from(["disc", "box"]),
)
def test_rays_hit_obstacles_at_the_analytic_distance(bearing, gap, size, off, shape):
    p = np.array([150.0, 300.0])
    dist = R + gap + size
    c = p + dist * np.array([math.cos(bearing + off), math.sin(bearing + off)])
    if shape == "disc":
        o, expect = Obstacle.disc(c, size), lambda a: ray_disc(p, a, c, size)
    else:
        dims = (2 * size, size)
        o, expect = Obstacle.box(c, dims), lambda a: ray_box(p, a, c, dims)
    world = OPEN.with_obstacles([o])
    th = bearing - 0.4
    vals = read_sensors(SimParams(world, sensors=RAYS), np.array([[*p, th]]))[0]
    angles = th + np.deg2rad(RAYS.angles_deg)
    t = np.array([min(expect(a), 600.0) for a in angles])
    np.testing.assert_allclose(vals, RAYS.response(np.maximum(t - R, 0.0)), atol=1e-9)
    for a, ti in zip(angles, t, strict=True):  # the kernel itself, beyond the sensors' range
        kind, half = o.kind, o.half
        got = ray_shape(*p, math.cos(a), math.sin(a), kind, *c, *half)
        assert got == pytest.approx(ti, abs=1e-9) if ti < 600 else got == math.inf


def test_rays_see_the_nearer_of_a_wall_and_an_obstacle():
    world = load_world("e1")
    pose = np.array([[110.0, 20.0, -math.pi / 2]])  # facing the bottom wall, 20 cm away
    base = read_sensors(SimParams(world, sensors=RAYS), pose)[0]
    near = world.with_obstacles([Obstacle.disc((110.0, 10.0), 2.0)])
    back = world.with_obstacles([Obstacle.disc((110.0, 38.0), 3.0)])  # behind the robot
    ahead = read_sensors(SimParams(near, sensors=RAYS), pose)[0]
    assert ahead[0] == pytest.approx(RAYS.response(np.array(10.0 - 2.0 - R)), abs=1e-9)
    assert base[0] == pytest.approx(RAYS.response(np.array(20.0 - R)), abs=1e-9)
    assert base[4] == pytest.approx(RAYS.response(np.array(25.0 - R)), abs=1e-9)
    back = read_sensors(SimParams(back, sensors=RAYS), pose)[0]
    assert back[4] == pytest.approx(RAYS.response(np.array(18.0 - 3.0 - R)), abs=1e-9)
    np.testing.assert_array_equal(back[:4], base[:4])


# --------------------------------------------------------------------------- contacts


@pytest.mark.parametrize(
    "obstacle,stop_x",
    [
        (Obstacle.disc((180.0, 300.0), 5.0), 180.0 - 5.0 - R),
        (Obstacle.box((185, 300), (10, 30)), 180 - R),
    ],
)
def test_driving_into_a_static_obstacle_stops_like_a_wall(obstacle, stop_x):
    world = OPEN.with_obstacles([obstacle])
    sim, poses, _, _ = drive(world, [[150.0, 300.0, 0.0]], [[[300.0, 300.0]]] * 300)
    assert sim.state.collisions[0] == 1
    assert bool(sim.state.in_contact[0])
    assert np.all(poses[:, 0, 0] <= stop_x + 1e-9)
    assert poses[-1, 0, 0] == pytest.approx(stop_x, abs=1e-6)
    np.testing.assert_allclose(poses[:, 0, 1], 300.0, atol=1e-9)  # head-on: no slide
    for _ in range(40):  # back off, then hit again: a second collision
        sim.step(np.array([[-300.0, -300.0]]))
    assert not sim.state.in_contact[0]
    for _ in range(60):
        sim.step(np.array([[300.0, 300.0]]))
    assert sim.state.collisions[0] == 2


def test_a_moving_obstacle_hitting_a_parked_robot_is_a_collision():
    world = OPEN.with_obstacles([Obstacle.disc((220.0, 300.0), 6.0, velocity=(-20.0, 0.0))])
    sim, poses, _, obs = drive(world, [[150.0, 300.0, 1.0]], [[[0.0, 0.0]]] * 250)
    assert sim.state.collisions[0] == 1
    first = int(np.argmax(np.any(np.abs(np.diff(poses[:, 0, :2], axis=0)) > 0, axis=1)))
    gap = np.hypot(*(obs[:, 0, 0, :2] - poses[:, 0, :2]).T)
    assert gap[first + 1] == pytest.approx(6.0 + R, abs=1e-6)  # pushed aside, not run over
    assert poses[-1, 0, 0] < 150.0 - 10.0  # pushed along
    np.testing.assert_allclose(poses[:, 0, 2], 1.0)  # (a push does not turn it)
    assert np.all(gap >= 6.0 + R - 1e-6)
    # no obstacle at all: no collision
    sim0, _, _, _ = drive(OPEN, [[150.0, 300.0, 1.0]], [[[0.0, 0.0]]] * 250)
    assert sim0.state.collisions[0] == 0


def test_the_robots_see_and_hit_each_other_only_when_asked():
    pose = [[150.0, 300.0, 0.0], [200.0, 300.0, math.pi]]
    for robots in (False, True):
        p = SimParams(OPEN, sensors=RAYS, robots_are_obstacles=robots)
        vals = read_sensors(p, np.array(pose))
        want = RAYS.response(np.array(50.0 - 2 * R)) if robots else 0.0
        np.testing.assert_allclose(vals[:, 0], want, atol=1e-12)
        sim, poses, _, _ = drive(
            OPEN, pose, [[[200.0, 200.0]] * 2] * 300, robots_are_obstacles=robots
        )
        gap = np.hypot(*(poses[:, 0, :2] - poses[:, 1, :2]).T)
        if robots:
            np.testing.assert_array_equal(sim.state.collisions, [1, 1])
            assert gap.min() >= 2 * R - 1e-9
        else:
            assert sim.state.collisions.sum() == 0 and gap.min() < 2 * R - 1.0
    with pytest.raises(ConfigError, match="overlap"):
        Simulator(OPEN, 2, robots_are_obstacles=True).reset(
            np.array([[150, 300, 0], [155, 300, 0]])
        )


# --------------------------------------------------------------------------- motion


def moving_world():
    e2 = load_world("e2")
    return e2.with_obstacles(
        [
            Obstacle.disc((130.0, 130.0), 5.0, (40.0, 27.0)),
            Obstacle.disc((160.0, 125.0), 3.0, (-13.0, 31.0)),
            Obstacle.box((170.0, 170.0), (8.0, 6.0), (-33.0, 20.0)),
            Obstacle.box((250.0, 250.0), (12.0, 12.0)),
            Obstacle.disc((50.0, 150.0), 8.0, (0.0, -25.0)),
        ]
    )


def test_moving_obstacles_bounce_inside_the_walls_and_apart():
    world = moving_world()
    sim, _, _, obs = drive(world, [[60.0, 60.0, 0.0]], [[[0.0, 0.0]]] * 3000)
    segs = wall_segments(world)
    os_ = world.obstacles
    for k, o in enumerate(os_):
        xy = obs[:, 0, k, :2]
        speed = np.hypot(*obs[:, 0, k, 2:].T)
        np.testing.assert_allclose(speed, math.hypot(*(o.velocity or (0, 0))), rtol=1e-12)
        if o.shape == "disc":
            assert seg_dist(xy, segs).min() >= o.radius - 1e-9
        else:  # no point of a wall inside the box, the box inside the world
            half = np.array(o.half)
            assert np.all((xy - half >= -1e-9) & (xy + half <= 300 + 1e-9))
            u = np.linspace(0, 1, 200)[:, None, None]
            wall_pts = (segs[None, :, :2] * (1 - u) + segs[None, :, 2:] * u).reshape(-1, 2)
            inside = np.abs(wall_pts[None] - xy[::3, None]) < half - 1e-9
            assert not inside.all(-1).any()
        if o.moving:
            assert np.ptp(xy[:, 0]) > 50 or np.ptp(xy[:, 1]) > 50  # it went places
        for j in range(k):
            p = os_[j]
            if o.shape == p.shape == "disc":
                d = np.hypot(*(xy - obs[:, 0, j, :2]).T)
                assert d.min() >= o.radius + p.radius - 1e-9
            elif o.shape == p.shape == "box":
                dx = np.abs(xy - obs[:, 0, j, :2]) - (np.array(o.half) + p.half)
                assert np.all(dx.max(1) >= -1e-9)


def test_waypoint_obstacles_go_round_at_their_speed():
    loop = ((40.0, 230.0), (70.0, 230.0), (70.0, 270.0))
    o = Obstacle("disc", (40.0, 250.0), 4.0, waypoints=loop, speed=5.0)
    world = load_world("e2").with_obstacles([o])
    dt = RobotParams().dt
    _, _, _, obs = drive(world, [[150.0, 150.0, 0.0]], [[[0.0, 0.0]]] * 4000)
    xy = np.concatenate([[o.center], obs[:, 0, 0, :2]])
    step = np.hypot(*np.diff(xy, axis=0).T)
    assert np.all(step <= 5.0 * dt + 1e-9)
    assert np.median(step) == pytest.approx(5.0 * dt, rel=1e-9)
    path = o.path()
    segs = np.hstack([path[:-1], path[1:]])
    assert seg_dist(xy, segs).min(1).max() < 1e-9  # always on its path
    perimeter = 30.0 + 40.0 + 50.0
    lap = round(perimeter / (5.0 * dt))
    start = round(20.0 / (5.0 * dt))  # (40, 250) -> (40, 230) first
    np.testing.assert_allclose(xy[start + lap], xy[start], atol=1e-6)


def test_each_robot_has_its_own_obstacles_and_batches_agree():
    world = moving_world()
    rng = np.random.default_rng(3)
    pose = sample_poses(SimParams(world), rng.choice(world.goal_rooms, 4), rng)
    cmds = rng.uniform(-300, 300, size=(400, 4, 2))
    _, poses, reads, obs = drive(world, pose, cmds, sensors=SensorParams(), seed=11)
    _, pq, _, oq = drive(world, pose, cmds, sensors=QUIET)
    for b in range(4):  # alone, each robot drives the same run (noise rows aside)
        _, p1, _, o1 = drive(world, pose[b : b + 1], cmds[:, b : b + 1], sensors=QUIET)
        np.testing.assert_array_equal(p1[:, 0], pq[:, b])
        np.testing.assert_array_equal(o1[:, 0], oq[:, b])
    # obstacles ignore the robots: the copies stay alike
    np.testing.assert_array_equal(obs[:, 0], obs[:, 3])
    _, poses2, reads2, _ = drive(world, pose, cmds, sensors=SensorParams(), seed=11)
    np.testing.assert_array_equal(poses, poses2)
    np.testing.assert_array_equal(reads, reads2)


def test_reset_obstacles_puts_one_robots_world_back():
    world = moving_world()
    sim = Simulator(world, 2)
    sim.reset(np.array([[60.0, 60.0, 0.0], [250.0, 60.0, 0.0]]))
    for _ in range(50):
        sim.step(np.zeros((2, 2)))
    moved = sim.state.obstacles[0].copy()
    sim.reset_obstacles([1])
    np.testing.assert_array_equal(sim.state.obstacles[0], moved)
    np.testing.assert_array_equal(sim.state.obstacles[1], SimParams(world).obstacle_start)


# --------------------------------------------------------------------------- the plain path


def test_obstacles_out_of_reach_change_nothing_bit_for_bit():
    """The obstacle kernels against the plain ones: far obstacles (a static disc, a box going
    round a loop) and a lone robot 'among robots' leave every pose and noisy reading alike."""
    far = OPEN.with_obstacles(
        [
            Obstacle.disc((560.0, 560.0), 8.0),
            Obstacle("box", (520.0, 60.0), size=(10, 6), waypoints=((520, 40), (560, 60)), speed=9),
        ]
    )
    pose = [[150.0, 300.0, 0.3], [8.0, 300.0, 2.0], [200.0, 6.0, -1.0]]  # two at a wall
    cmds = [[[200.0, 100.0], [300.0, 150.0], [250.0, -50.0]]] * 600
    noisy = SensorParams()
    a = drive(OPEN, pose, cmds, sensors=noisy, seed=5)
    b = drive(far, pose, cmds, sensors=noisy, seed=5)
    c = drive(OPEN, pose, cmds, sensors=noisy, seed=5, robots_are_obstacles=True)
    assert a[0].state.collisions.sum() > 0
    for other in (b, c):
        np.testing.assert_array_equal(a[1], other[1])
        np.testing.assert_array_equal(a[2], other[2])
        np.testing.assert_array_equal(a[0].state.collisions, other[0].state.collisions)
    e2 = load_world("e2")
    w = np.array([[-300, 300], [-250, 200], [-120, 80], [0, 0], [0, 0], [80, -120], [200, -250]])
    w = np.vstack([w, [300, -300]])
    runs = []
    for robots in (False, True):  # one robot in closed loop, the noise on
        sim = Simulator(e2, 1, seed=2, robots_are_obstacles=robots)
        r = [sim.reset(rooms=np.array([1]))]
        for _ in range(800):
            r.append(sim.step(200.0 + r[-1] @ w))
        runs.append((np.array(r), sim.state.pose.copy(), sim.state.collisions.copy()))
    for x, y in zip(*runs, strict=True):
        np.testing.assert_array_equal(x, y)


# --------------------------------------------------------------------------- world files

GOOD = """
[[obstacles]]
shape = "disc"
center = [140.0, 120.0]
radius = 5.0
[[obstacles]]
shape = "box"
center = [80.0, 20.0]
size = [10.0, 6.0]
velocity = [3.0, -2.0]
[[obstacles]]
shape = "disc"
center = [120.0, 135.0]
radius = 3.0
waypoints = [[120.0, 130.0], [150.0, 130.0]]
speed = 4.0
"""


def e1_with(snippet: str) -> str:
    from rcnav.env.world import builtin_world_path

    return builtin_world_path("e1").read_text() + snippet


def test_world_file_obstacles_are_read(tmp_path, capsys):
    path = tmp_path / "obs.toml"
    path.write_text(e1_with(GOOD))
    assert main(["world", "check", str(path)]) == 0
    out, _ = capsys.readouterr()
    assert "3 obstacles (2 moving)" in out
    world = load_world(path)
    assert world.obstacles[0] == Obstacle.disc((140, 120), 5)
    assert world.obstacles[1] == Obstacle.box((80, 20), (10, 6), (3, -2))
    assert world.obstacles[2].waypoints == ((120.0, 130.0), (150.0, 130.0))
    blocking = '[[obstacles]]\nshape = "disc"\ncenter = [27.5, 50.0]\nradius = 4.0\n'
    assert main(["world", "check", str(_write(tmp_path, e1_with(blocking)))]) == 2
    capsys.readouterr()
    allowed = blocking + "may_block_door = true\n"
    assert main(["world", "check", str(_write(tmp_path, e1_with(allowed)))]) == 0


def _write(tmp_path, text):
    path = tmp_path / "w.toml"
    path.write_text(text)
    return path


def _disc(**kw) -> str:
    fields = {"shape": '"disc"', "center": "[140.0, 120.0]", "radius": "5.0"} | kw
    body = "".join(f"{k} = {v}\n" for k, v in fields.items() if v is not None)
    return "[[obstacles]]\n" + body


BAD = [
    (_disc(shape='"cone"'), "obstacles[0].shape", "disc"),
    (_disc(radius="12.0"), "obstacles[0].radius", "2 to 10"),
    (_disc(radius="1.0"), "obstacles[0].radius", "2 to 10"),
    (_disc(radius='"big"'), "obstacles[0].radius", "number"),
    (_disc(radius=None), "obstacles[0].radius", "missing"),
    (_disc(size="[3.0, 3.0]"), "obstacles[0].size", "not for a disc"),
    (_disc(shape='"box"', radius=None, size="[0.0, 3.0]"), "obstacles[0].size", "positive"),
    (_disc(shape='"box"', radius=None), "obstacles[0].size", "missing"),
    (_disc(center=None), "obstacles[0].center", "missing"),
    (_disc(center="[150.0]"), "obstacles[0].center", "[x, y]"),
    (_disc(center="[52.0, 100.0]"), "obstacles[0].center", "overlaps the wall"),
    (_disc(center="[300.0, 100.0]"), "obstacles[0].center", "no room"),
    (_disc(center="[27.5, 52.0]"), "obstacles[0].center", "doorway"),
    (_disc(velocity="[1.0]"), "obstacles[0].velocity", "[x, y]"),
    (
        _disc(velocity="[1.0, 0.0]", waypoints="[[140, 130], [130, 130]]", speed="2.0"),
        "obstacles[0].velocity",
        "not both",
    ),
    (_disc(waypoints="[[140, 130], [130, 130]]"), "obstacles[0].speed", "missing"),
    (_disc(speed="3.0"), "obstacles[0].speed", "only with waypoints"),
    (_disc(waypoints="[[140, 130]]", speed="2.0"), "obstacles[0].waypoints", "at least 2"),
    (_disc(waypoints="[[140, 130], [140, 148]]", speed="2.0"), "obstacles[0].waypoints", "wall"),
    (
        _disc(waypoints="[[140, 130], [137.5, 60]]", speed="2.0"),
        "obstacles[0].waypoints",
        "doorway",
    ),
    (_disc(waypoints="[[140, 130], [130, 130]]", speed="-2.0"), "obstacles[0].speed", "(0,"),
    (_disc(may_block_door="1"), "obstacles[0].may_block_door", "true or false"),
    (_disc(colour='"red"'), "obstacles[0].colour", "unknown key"),
    (
        _disc() + _disc(center="[143.0, 120.0]", velocity="[1.0, 1.0]"),
        "obstacles[1].center",
        "start clear",
    ),
    ("obstacles = 3\n", "obstacles", "array of tables"),
]


@pytest.mark.parametrize("snippet,field,words", BAD)
def test_bad_obstacles_are_one_line_errors_naming_the_field(
    tmp_path, capsys, snippet, field, words
):
    path = _write(tmp_path, e1_with(snippet) if snippet.startswith("[[") else snippet + e1_with(""))
    assert main(["world", "check", str(path)]) == 2
    out, err = capsys.readouterr()
    assert out == "" and "Traceback" not in err
    assert err.count("\n") == 1 and str(path) in err
    assert f"{field}" in err and words in err, err


def test_with_obstacles_checks_as_a_file_does():
    e1 = load_world("e1")
    with pytest.raises(WorldError, match=r"^e1 \(obstacles added\): obstacles\[0\]\.radius"):
        e1.with_obstacles([Obstacle.disc((140, 120), 20.0)])
    with pytest.raises(WorldError, match=r"obstacles\[1\]\.center: .* doorway"):
        e1.with_obstacles([Obstacle.disc((140, 120), 3.0)]).with_obstacles(
            [Obstacle.disc((82.5, 40.0), 3.0)]
        )
    with pytest.raises(WorldError, match="expected an Obstacle"):
        e1.with_obstacles([(150, 150, 3.0)])
    with pytest.raises(WorldError, match=r"obstacles\[0\]\.center: expected \[x, y\]"):
        e1.with_obstacles([Obstacle("disc", [140.0], 3.0)])
    listed = Obstacle("disc", [140, 120], 3, velocity=np.array([1, 2]))
    assert listed == Obstacle.disc((140.0, 120.0), 3.0, (1.0, 2.0)) and hash(listed)
    w = e1.with_obstacles([Obstacle.disc((140, 120), 3.0)])
    assert (w.name, w.source, w.sha256) == (e1.name, e1.source, e1.sha256)
    assert e1.obstacles == () and len(w.obstacles) == 1


# --------------------------------------------------------------------------- random discs


def test_random_discs_are_seeded_and_keep_clear():
    world = load_world("e2")
    starts = np.array([[50.0, 50.0, 0.0], [250.0, 250.0, 1.0]])
    a = random_discs(world, np.random.default_rng(4), 3, speed=12.0, avoid=starts)
    b = random_discs(world, np.random.default_rng(4), 3, speed=12.0, avoid=starts)
    assert a == b and len(a) == 3 * world.n_rooms
    assert a != random_discs(world, np.random.default_rng(5), 3, speed=12.0, avoid=starts)
    xy = np.array([o.center for o in a])
    r = np.array([o.radius for o in a])
    np.testing.assert_array_equal(np.bincount(world.locate(xy))[1:], 3)
    assert np.all((r >= 3.0) & (r <= 6.0))
    np.testing.assert_allclose([math.hypot(*o.velocity) for o in a], 12.0)
    doors = np.array([d.center for d in world.doors])
    assert (np.hypot(*(xy[:, None] - doors[None]).transpose(2, 0, 1)) - r[:, None]).min() >= (
        MIN_DOOR_DISTANCE
    )
    assert (
        np.hypot(*(xy[:, None] - starts[None, :, :2]).transpose(2, 0, 1)) - r[:, None]
    ).min() >= 15
    d = np.hypot(*(xy[:, None] - xy[None]).transpose(2, 0, 1)) - r[:, None] - r[None]
    assert d[~np.eye(len(a), dtype=bool)].min() >= 12.0
    assert (seg_dist(xy, wall_segments(world)) - r[:, None]).min() >= 12.0
    w = world.with_obstacles(a)  # valid by construction
    sim = Simulator(w, 16, seed=1)
    sim.reset()  # poses drawn clear of them
    assert sim.state.collisions.sum() == 0
    with pytest.raises(ConfigError, match="no free place"):
        random_discs(world, np.random.default_rng(0), 60)


# --------------------------------------------------------------------------- figures


def test_draw_world_draws_the_obstacles():
    import matplotlib.pyplot as plt

    from rcnav.experiment.plots import draw_world

    world = load_world("e2").with_obstacles(
        [
            Obstacle.disc((150, 150), 5.0),
            Obstacle.box((250, 50), (20, 10)),
            Obstacle.disc((150, 250), 4.0, (10.0, 0.0)),
            Obstacle("disc", (40, 250), 4.0, waypoints=((40, 230), (70, 230)), speed=5.0),
        ]
    )
    fig, ax = plt.subplots()
    draw_world(ax, world)
    patches = ax.patches
    assert len(patches) == 4
    assert [p.get_facecolor()[3] > 0 for p in patches] == [True, True, False, False]
    assert len(ax.texts) == world.n_rooms + 1  # the room numbers and one arrow
    plt.close(fig)
