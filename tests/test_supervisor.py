"""The supervisor (teacher): routes on the door graph, smooth bounded commands, noise bursts."""

from __future__ import annotations

import numpy as np
import pytest
from independent import bfs_hops, door_graph

from rcnav.env.simulator import Simulator
from rcnav.env.task import NavigationTask
from rcnav.errors import ConfigError
from rcnav.teacher.supervisor import Supervisor, SupervisorConfig, task_rules

MAX_SPEED = 300.0
STARTS_PER_ROUTE = 3
ROUTE_STEP_LIMIT = 5000


# --------------------------------------------------------------------------- independent helpers


def expected_next(graph: dict[int, set[int]], current: int, goal: int) -> int:
    """The smallest-id neighbour one door closer to the goal (the documented tie-break)."""
    if current == goal:
        return goal
    to_goal = bfs_hops(graph, goal)
    return min(n for n in graph[current] if to_goal[n] == to_goal[current] - 1)


class Teacher:
    """The supervisor under its recording task, as `record` runs it: goals from the task."""

    def __init__(self, sim: Simulator, sup: Supervisor, seed: int):
        self.task = NavigationTask(sim, task_rules(sup.config), np.random.default_rng(seed))
        self.task.reset()
        self.sup = sup
        sup.reset(sim.state, self.task.goal)

    def after_step(self) -> None:
        """Advance the task by the simulator's step and hand the new goals to the supervisor."""
        new = self.task.update().new_goal
        if new.any():
            self.sup.set_goal(np.flatnonzero(new), self.task.goal[new])


def dedup(seq) -> list[int]:
    out: list[int] = []
    for r in seq:
        if not out or out[-1] != r:
            out.append(int(r))
    return out


def drive_routes(world, seed: int):
    """Every route from STARTS_PER_ROUTE random starts, one batch, no perturbation.

    Returns starts, goals, room history (T, B) up to the step each robot reached its goal,
    the step it arrived (-1 if never), collisions (B,), commands and executed (T, B, 2).
    """
    starts = np.repeat([a for a, _ in world.routes], STARTS_PER_ROUTE)
    goals = np.repeat([b for _, b in world.routes], STARTS_PER_ROUTE)
    B = len(starts)
    sim = Simulator(world, n_robots=B, seed=seed)
    sup = Supervisor(sim.params, seed=seed + 1)
    readings = sim.reset(rooms=starts)
    assert np.array_equal(sim.state.room, starts)
    sup.reset(sim.state, goals=goals)
    rooms, cmds, execs = [sim.state.room.copy()], [], []
    arrived = np.full(B, -1)
    for t in range(ROUTE_STEP_LIMIT):
        cmd, executed, perturbed = sup.act(sim.state, readings, perturb=False)
        assert not perturbed.any()
        cmds.append(cmd.copy())
        execs.append(executed.copy())
        readings = sim.step(executed)
        rooms.append(sim.state.room.copy())
        newly = (arrived < 0) & (sim.state.room == goals)
        arrived[newly] = t + 1
        if (arrived >= 0).all():
            break
    return starts, goals, np.array(rooms), arrived, sim.state.collisions.copy(), cmds, execs


@pytest.fixture(scope="module", params=["e1", "e2"])
def route_run(request):
    world = request.getfixturevalue(request.param)
    return world, drive_routes(world, seed=100 + len(request.param))


# --------------------------------------------------------------------------- routes


def test_route_counts(e1, e2):
    assert len(e1.routes) == 6
    assert len(e2.routes) == 12


def test_every_route_completed_on_a_shortest_path(route_run):
    world, (starts, goals, rooms, arrived, collisions, _, _) = route_run
    graph = door_graph(world)
    assert (arrived > 0).all(), f"robots that never reached the goal: {np.flatnonzero(arrived < 0)}"
    assert collisions.sum() == 0, f"collisions per robot: {collisions.tolist()}"
    for b, (s, g) in enumerate(zip(starts, goals, strict=True)):
        visited = dedup(rooms[: arrived[b] + 1, b])
        assert visited[0] == s and visited[-1] == g
        # consecutive rooms share a door and the length is the BFS distance
        for u, v in zip(visited[:-1], visited[1:], strict=True):
            assert v in graph[u], f"robot {b}: {u} -> {v} without a door ({visited})"
        assert len(visited) - 1 == bfs_hops(graph, s)[g], f"robot {b} {s}->{g}: {visited}"
        assert world.is_shortest(visited)
        assert visited == world.route(int(s), int(g)), f"robot {b} {s}->{g}: {visited}"


def test_same_junction_same_decision(route_run):
    world, (starts, goals, rooms, arrived, *_rest) = route_run
    graph = door_graph(world)
    decisions: dict[tuple[int, int], set[int]] = {}
    for b, g in enumerate(goals):
        visited = dedup(rooms[: arrived[b] + 1, b])
        for u, v in zip(visited[:-1], visited[1:], strict=True):
            decisions.setdefault((u, int(g)), set()).add(v)
    assert decisions, "no room changes observed"
    for (u, g), nxt in decisions.items():
        assert nxt == {expected_next(graph, u, g)}, f"at room {u} for goal {g}: went to {nxt}"


def test_next_room_table_matches_bfs(e1, e2):
    for world in (e1, e2):
        graph = door_graph(world)
        for c in world.room_ids:
            for g in world.room_ids:
                ci, gi = world.room_index(np.array([c, g]))
                assert world.next_room[ci, gi] == expected_next(graph, int(c), int(g))
    # E2 has equal-length alternatives (1 -> 9 via 2 or via 4): the tie-break must pick one
    assert e2.route(1, 9) == [1, 2, 5, 8, 9]


def test_route_commands_bounded_and_smooth(route_run):
    _, (_, _, _, arrived, _, cmds, execs) = route_run
    cmd, ex = np.array(cmds), np.array(execs)
    assert np.abs(cmd).max() <= MAX_SPEED and np.abs(ex).max() <= MAX_SPEED
    assert np.array_equal(cmd, ex)
    delta = np.abs(np.diff(cmd, axis=0)).max(-1)  # (T - 1, B)
    # only up to each robot's arrival (afterwards new goals are drawn: see the long-run test)
    steps = np.arange(delta.shape[0])[:, None]
    mask = steps + 1 < arrived[None, :]
    # measured about 112 steps/s per 32 ms step at the worst room change
    assert delta[mask].max() < 160, delta[mask].max()


# --------------------------------------------------------------------------- long runs, noise


def long_run(world, n_robots: int, n_steps: int, seed: int, perturb: bool = True):
    sim = Simulator(world, n_robots=n_robots, seed=seed)
    sup = Supervisor(sim.params, seed=seed + 1)
    readings = sim.reset()
    teacher = Teacher(sim, sup, seed + 2)
    out = {k: [] for k in ("cmd", "exec", "pert", "room", "segment", "offset", "goal")}
    starts = []  # (t, b, length) of every burst started
    for t in range(n_steps):
        left_before = sup.state.burst_left.copy()
        cmd, executed, perturbed = sup.act(sim.state, readings, perturb=perturb)
        for b in np.flatnonzero(perturbed & (left_before == 0)):
            starts.append((t, int(b), int(sup.state.burst_left[b]) + 1))
        out["cmd"].append(cmd.copy())
        out["exec"].append(executed.copy())
        out["pert"].append(perturbed.copy())
        out["room"].append(sim.state.room.copy())
        out["segment"].append(teacher.task.segment.copy())
        out["goal"].append(sup.state.goal.copy())
        out["offset"].append(sup.state.burst_offset.copy())
        readings = sim.step(executed)
        teacher.after_step()
    res = {k: np.array(v) for k, v in out.items()}
    res["bursts"] = starts
    res["collisions"] = sim.state.collisions.copy()
    res["config"] = sup.config
    return res


@pytest.fixture(scope="module")
def noisy_e1(e1):
    return long_run(e1, n_robots=16, n_steps=4000, seed=21)


@pytest.fixture(scope="module")
def noisy_e2(e2):
    return long_run(e2, n_robots=16, n_steps=4000, seed=22)


@pytest.mark.parametrize("which", ["noisy_e1", "noisy_e2"])
def test_noise_bursts(which, request):
    r = request.getfixturevalue(which)
    cfg = r["config"]
    pert, cmd, ex = r["pert"], r["cmd"], r["exec"]
    frac = pert.mean()
    # p = 0.003 per free step, mean burst 37.5 steps -> about 10 % (measured 10-12.5 %)
    assert 0.05 <= frac <= 0.16, frac
    # every burst that started has a drawn length within the limits
    lengths = np.array([n for _, _, n in r["bursts"]])
    assert len(lengths) > 50
    assert lengths.min() >= cfg.noise_min_len and lengths.max() <= cfg.noise_max_len
    # each burst is perturbed for exactly its length (or until the run ends)
    T = pert.shape[0]
    for t, b, n in r["bursts"]:
        assert pert[t : t + n, b].all()
    # runs of perturbed steps are one or more back-to-back bursts
    for b in range(pert.shape[1]):
        x = np.diff(np.concatenate([[0], pert[:, b].astype(int), [0]]))
        for s, e in zip(np.flatnonzero(x == 1), np.flatnonzero(x == -1), strict=True):
            if e == T:
                continue
            n = e - s
            k = np.arange(1, n // cfg.noise_min_len + 1)
            assert np.any((k * cfg.noise_min_len <= n) & (n <= k * cfg.noise_max_len)), n
    # the executed command differs only where perturbed, and is the clipped offset command there
    differs = np.any(ex != cmd, axis=-1)
    assert not np.any(differs & ~pert)
    want = np.clip(cmd + r["offset"], -MAX_SPEED, MAX_SPEED)
    assert np.allclose(ex[pert], want[pert])
    # where perturbed but equal, both wheels were pushed against the limit
    same = pert & ~differs
    assert np.all(np.abs(cmd[same]) == MAX_SPEED)
    assert np.abs(ex[pert] - cmd[pert]).mean() > 30  # the bursts are real deviations
    # the supervisor still avoids walls (measured 0 collisions over 64,000 steps)
    assert r["collisions"].sum() <= 3, r["collisions"].tolist()


@pytest.mark.parametrize("which", ["noisy_e1", "noisy_e2"])
def test_long_run_commands_bounded_and_smooth(which, request):
    r = request.getfixturevalue(which)
    cmd, ex, room, seg = r["cmd"], r["exec"], r["room"], r["segment"]
    assert np.abs(cmd).max() <= MAX_SPEED and np.abs(ex).max() <= MAX_SPEED
    assert np.all(np.isfinite(cmd)) and np.all(np.isfinite(ex))
    delta = np.abs(np.diff(cmd, axis=0)).max(-1)  # (T - 1, B)
    # A new goal (often behind the robot) gives the largest jumps: 300-328 steps/s over four seeds
    # a world (2 * MAX_SPEED without the smoothing).
    assert delta.max() < 360, delta.max()
    assert np.percentile(delta[4:], 99.5) < 25  # measured about 13
    # Away from room and goal changes (and the start) the command is smooth: measured <= 37 over
    # three seeds a world. Not so in the goal room, where during the dwell the robot turns to a
    # new interior point whenever it reaches one (jumps of up to 160).
    T, B = room.shape
    quiet = room != r["goal"]
    quiet[:4] = False
    for t in range(1, T):
        change = (room[t] != room[t - 1]) | (seg[t] != seg[t - 1])
        if change.any():
            quiet[t : t + 4, change] = False
    m = quiet[1:] & quiet[:-1]
    assert m.mean() > 0.5
    assert delta[m].max() < 80, delta[m].max()


# --------------------------------------------------------------------------- determinism


def test_same_seed_same_commands(e2):
    a = long_run(e2, n_robots=4, n_steps=500, seed=5)
    b = long_run(e2, n_robots=4, n_steps=500, seed=5)
    for k in ("cmd", "exec", "pert", "room", "segment"):
        assert np.array_equal(a[k], b[k]), k
    c = long_run(e2, n_robots=4, n_steps=500, seed=6)
    assert not np.array_equal(a["cmd"], c["cmd"])


def test_goals_given_and_set(e2):
    """The supervisor heads for the goals it is given; each new goal gets an interior point."""
    sim = Simulator(e2, n_robots=8, seed=3)
    sup = Supervisor(sim.params, seed=4)
    sim.reset()
    goals = np.array([1, 3, 7, 9, 1, 3, 7, 9])
    sup.reset(sim.state, goals)
    assert np.array_equal(sup.state.goal, goals)
    points = sup.config.interior_points
    assert ((sup.state.interior >= 0) & (sup.state.interior < points)).all()
    before = sup.state.interior.copy()
    for _ in range(20):
        sup.set_goal(np.array([0, 2]), np.array([9, 1]))
    assert sup.state.goal[0] == 9 and sup.state.goal[2] == 1
    assert np.array_equal(sup.state.goal[[1, 3, 4]], goals[[1, 3, 4]])
    assert np.array_equal(sup.state.interior[[1, 3, 4]], before[[1, 3, 4]])


def test_goal_set_all_visits_non_goal_rooms(e2):
    """goal_set="all" draws goals among every room, and the robots drive into them."""
    from rcnav.teacher.recording import record

    data = record(e2, 40_000, n_robots=8, seed=5, supervisor=SupervisorConfig(goal_set="all"))
    goals = set(np.unique(data.goal).tolist())
    assert goals - set(e2.goal_rooms.tolist())  # some goals are not goal rooms
    assert goals <= set(e2.room_ids.tolist())
    # every drawn goal differs from the room the robot was in when it was drawn
    new = np.flatnonzero(np.diff(data.segment, axis=1).ravel() > 0)
    b, t = np.unravel_index(new, (data.n_sequences, data.n_steps - 1))
    assert np.all(data.goal[b, t + 1] != data.room[b, t + 1])
    # goals given the default set stay goal rooms
    base = record(e2, 8_000, n_robots=8, seed=5)
    assert np.isin(base.goal, e2.goal_rooms).all()


# --------------------------------------------------------------------------- config


@pytest.mark.parametrize(
    "kwargs",
    [
        {"speed": -1.0},
        {"speed": 0.0},
        {"speed": float("nan")},
        {"speed": float("inf")},
        {"smoothing": 1.5},
        {"smoothing": 1.0},
        {"smoothing": -0.1},
        {"grid": 0.0},
        {"arrive_radius": -2.0},
        {"noise_start_prob": 1.0},
        {"noise_start_prob": -0.01},
        {"noise_min_len": 0},
        {"noise_min_len": 70, "noise_max_len": 60},
        {"interior_points": 0},
        {"max_segment_steps": 0},
        {"goal_set": "corners"},
        {"turn_back_angle": 0.0},
        {"turn_back_angle": 4.0},
        {"turn_back_angle": float("nan")},
        {"goal_dwell_steps": -1},
    ],
)
def test_config_rejects_nonsense(kwargs):
    field = next(iter(kwargs))
    with pytest.raises(ConfigError, match=field):
        SupervisorConfig(**kwargs)


def test_config_accepts_defaults_and_edges():
    SupervisorConfig()
    SupervisorConfig(smoothing=0.0, noise_start_prob=0.0, noise_min_len=5, noise_max_len=5)
    SupervisorConfig(turn_back_angle=np.pi, goal_dwell_steps=0)


@pytest.mark.parametrize("turn_back_angle", [np.pi, 2.6])
def test_turn_back_direction(e2, turn_back_angle):
    """Facing just left or just right of straight away from the route: beyond turn_back_angle
    the turn is always to the left (right wheel faster); at pi each turns the shorter way."""
    cfg = SupervisorConfig(turn_back_angle=turn_back_angle, smoothing=0.0)
    sim = Simulator(e2, n_robots=2, seed=1)
    sup = Supervisor(sim.params, cfg, seed=2)
    xy = np.array([[50.0, 250.0], [50.0, 250.0]])  # middle of room 1, far from every wall
    ci, ni = e2.room_index(np.array([1, 2]))
    d = sup.fields.direction(np.full(2, sup.fields.door_field[ci, ni]), xy)
    # headings that put the route 0.2 rad short of straight behind, on the left and on the right
    away = np.arctan2(d[:, 1], d[:, 0]) + np.pi + np.array([0.2, -0.2])
    sim.reset(pose=np.column_stack([xy, away]))
    sup.reset(sim.state, goals=np.array([3, 3]))
    turn = np.diff(sup.steer(sim.state, np.zeros((2, 8))), axis=1)[:, 0]  # right - left wheel
    if turn_back_angle < np.pi:
        assert (turn > 0).all()
    else:
        assert turn[0] > 0 > turn[1]


def test_goal_dwell_moves_on_to_another_point_on_reaching_one(e1):
    """During a dwell the interior target changes exactly when the robot reaches it."""
    sim = Simulator(e1, n_robots=8, seed=3)
    cfg = SupervisorConfig(goal_dwell_steps=600)
    sup = Supervisor(sim.params, cfg, seed=4)
    readings = sim.reset()
    teacher = Teacher(sim, sup, 5)
    changes = 0
    for _ in range(5000):
        goal, point = sup.state.goal.copy(), sup.state.interior.copy()
        xy, room = sim.state.pose[:, :2].copy(), sim.state.room.copy()
        _, executed, _ = sup.act(sim.state, readings, perturb=False)
        same_goal = sup.state.goal == goal
        target = sup.fields.interior_xy[e1.room_index(goal), point]
        reached = (room == goal) & (np.hypot(*(xy - target).T) < cfg.arrive_radius)
        moved = same_goal & (sup.state.interior != point)
        assert not np.any(moved & ~reached)  # a new point only on reaching the old one
        changes += int(moved.sum())
        readings = sim.step(executed)
        teacher.after_step()
    assert changes >= 4


def _goal_room_stays(world, cfg, steps=4000, n_robots=4):
    """Steps each robot spent in its goal room up to each goal switch (rooms[t]: before act)."""
    sim = Simulator(world, n_robots=n_robots, seed=7)
    sup = Supervisor(sim.params, cfg, seed=8)
    readings = sim.reset()
    teacher = Teacher(sim, sup, 9)
    rooms, goals = [], []
    for _ in range(steps):
        _, executed, _ = sup.act(sim.state, readings, perturb=False)
        rooms.append(sim.state.room.copy())
        goals.append(sup.state.goal.copy())
        readings = sim.step(executed)
        teacher.after_step()
    rooms, goals = np.array(rooms), np.array(goals)
    stays = []
    for b in range(n_robots):
        for t in np.flatnonzero(goals[1:, b] != goals[:-1, b]) + 1:
            old = goals[t - 1, b]
            inside = 0
            while t - inside >= 0 and rooms[t - inside, b] == old:
                inside += 1
            stays.append(inside)
    return stays


def test_goal_dwell_switches_a_fixed_time_into_the_goal_room(e1):
    """With goal_dwell_steps N each goal is replaced on the robot's (N + 2)-th step inside it:
    the step it arrives, N steps of dwell, then the step that ends the visit."""
    stays = _goal_room_stays(e1, SupervisorConfig(goal_dwell_steps=40))
    assert len(stays) >= 4 and set(stays) == {42}


# --------------------------------------------------------------------------- steering equations


def expected_steer(sup: Supervisor, sim: Simulator, readings: np.ndarray) -> np.ndarray:
    """`Supervisor.steer`'s documented equations, with scipy's bilinear interpolation."""
    from scipy.ndimage import map_coordinates

    cfg, world, f, st, state = sup.config, sim.world, sup.fields, sup.state, sim.state
    ci, gi = world.room_index(state.room), world.room_index(st.goal)
    ni = world.room_index(world.next_room[ci, gi])
    field = np.where(ci == gi, f.interior_field[gi, st.interior], f.door_field[ci, ni])
    xy, th = state.pose[:, :2], state.pose[:, 2]
    coords = np.stack([xy[:, 1] / f.grid - 0.5, xy[:, 0] / f.grid - 0.5])
    d = np.array(
        [
            [map_coordinates(f.dirs[fi, :, :, k], coords[:, [b]], order=1)[0] for k in (0, 1)]
            for b, fi in enumerate(field)
        ]
    )
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    err = np.angle(np.exp(1j * (np.arctan2(d[:, 1], d[:, 0]) - th)))
    err[err < -cfg.turn_back_angle] += 2 * np.pi
    angles = np.asarray(sim.params.sensors.angles_deg)
    front = readings[:, np.abs(angles) < 60].max(axis=1)
    v = cfg.speed * np.maximum(np.cos(err), 0)
    v = v * (1 - cfg.front_slowdown * front)
    a = np.deg2rad(angles)
    w_avoid = -np.sign(a) * np.sqrt(np.maximum(np.cos(a), 0)) * (np.abs(a) < np.pi / 2 + 0.1)
    turn = cfg.turn_gain * err + cfg.avoid_gain * readings @ w_avoid
    cmd = np.column_stack([v - turn, v + turn])
    cmd = cfg.smoothing * st.last_command + (1 - cfg.smoothing) * cmd
    return np.clip(cmd, -MAX_SPEED, MAX_SPEED)


@pytest.mark.parametrize(
    "kwargs",
    [{}, {"turn_gain": 90.0, "avoid_gain": 250.0, "front_slowdown": 0.3}],
)
def test_steer_follows_its_equations(e2, kwargs):
    """Along noisy drives (bursts, walls near), every robot's command is the documented one."""
    sim = Simulator(e2, n_robots=12, seed=11)
    sup = Supervisor(sim.params, SupervisorConfig(**kwargs), seed=12)
    readings = sim.reset()
    teacher = Teacher(sim, sup, 13)
    near_wall = 0
    for t in range(600):
        if t % 20 == 0:
            got = sup.steer(sim.state, readings)
            np.testing.assert_allclose(got, expected_steer(sup, sim, readings), atol=1e-7)
            near_wall += int((readings.max(axis=1) > 0.3).sum())
        _, executed, _ = sup.act(sim.state, readings, perturb=True)
        readings = sim.step(executed)
        teacher.after_step()
    assert near_wall > 0  # the avoidance and front terms were exercised
