"""Closed-loop protocol: warm-up segments, restarts after a timeout, scored runs."""

from __future__ import annotations

import numpy as np
import pytest

from rcnav.env.simulator import Simulator
from rcnav.errors import ConfigError
from rcnav.experiment import closed_loop as evaluation
from rcnav.rchc.config import HierarchyConfig
from rcnav.rchc.controller import Controller
from rcnav.rchc.model import RCHC
from rcnav.teacher.recording import record


@pytest.fixture(scope="module")
def model(e1):
    data = record(e1, 32_000, n_robots=16, seed=11)
    m = RCHC.create(e1, HierarchyConfig(seed=3))
    m.fit_localization([data])
    m.fit_navigation([data])
    return m


def _states(ctrl: Controller) -> list[np.ndarray]:
    return [ctrl.x_loc, ctrl.x_nav, ctrl.x_mem, ctrl.loc_out, ctrl.loc_raw, ctrl.command]


def test_controller_reset_restarts_one_robot_as_a_fresh_controller(model):
    rng = np.random.default_rng(0)
    readings = rng.random((50, 3, 8)) * 0.5
    goal = model.world.goal_rooms[[0, 1, 2]]
    ctrl = Controller(model, 3)
    for t in range(20):
        ctrl.act(readings[t], goal)
    before = [a.copy() for a in _states(ctrl)]
    ctrl.reset(np.array([1]))
    for a, b in zip(_states(ctrl), before, strict=True):
        assert not a[1].any()
        np.testing.assert_array_equal(a[[0, 2]], b[[0, 2]])
    # from here robot 1 acts exactly as a new controller fed the same readings
    fresh = Controller(model, 1)
    for t in range(20, 50):
        got = ctrl.act(readings[t], goal)[1]
        want = fresh.act(readings[t, 1:2], goal[1:2])[0]
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-9)  # batch of 3 against 1
    assert np.abs(fresh.command).max() > 0


@pytest.fixture
def spinning(monkeypatch):
    """Robots that turn on the spot (never leave their room); teleports are recorded."""
    moves: list[tuple[list[int], np.ndarray, bool]] = []
    teleport = Simulator.teleport

    def act(self, readings, goal, true_rooms=None):
        self.t += 1
        self.calls = getattr(self, "calls", 0) + 1
        return np.tile([-150.0, 150.0], (self.n_robots, 1))

    def spy(self, index, pose, fresh=False):
        teleport(self, index, pose, fresh=fresh)
        moves.append((list(index), self.state.room[list(index)].copy(), fresh))

    monkeypatch.setattr(Controller, "act", act)
    monkeypatch.setattr(Simulator, "teleport", spy)
    return moves


def test_a_timed_out_robot_restarts_in_a_goal_room_and_is_not_scored(model, spinning):
    res = evaluation.closed_loop(model, 4, seed=0, n_robots=2, warmup="controller")
    # warm-ups never end in a goal room, so nothing is scored and every timeout restarts
    assert res.runs == []
    assert res.restarts == len(spinning) >= 2
    assert res.summary()["restarts"] == res.restarts
    goals = set(model.world.goal_rooms.tolist())
    for _, rooms, fresh in spinning:
        assert fresh and set(rooms.tolist()) <= goals
    assert res.loc_current_total == 0  # warm-up segments are not scored for localization


@pytest.mark.parametrize("warmup", evaluation.WARMUP_DRIVERS)
def test_without_restart_a_timeout_is_scored_in_place(model, spinning, warmup):
    res = evaluation.closed_loop(model, 4, seed=0, n_robots=2, restart=False, warmup=warmup)
    assert res.restarts == 0 and not spinning
    assert len(res.runs) == 4
    assert not any(r.completed for r in res.runs)


def test_the_supervisor_drives_the_warm_ups_while_the_controller_listens(model, spinning):
    """With a controller that only spins, every warm-up (the supervisor's) reaches its goal room
    and every scored run (the controller's) times out and is followed by a restart and a new
    warm-up; the controller is called at every step of the drive."""
    calls = []
    act = Controller.act

    def counting(self, readings, goal, true_rooms=None):
        calls.append(1)
        return act(self, readings, goal, true_rooms)

    Controller.act = counting
    try:
        res = evaluation.closed_loop(model, 4, seed=0, n_robots=2)
    finally:
        Controller.act = act
    assert len(res.runs) == 4
    assert not any(r.completed for r in res.runs)
    goals = model.world.goal_rooms.tolist()
    assert all(r.start_room in goals and r.rooms == [r.start_room] for r in res.runs)
    # one restart per failed run, except the last of each robot (the drive ends first)
    assert res.restarts >= len(res.runs) - 2 and len(spinning) == res.restarts
    assert len(calls) == res.poses.shape[1]
    assert res.loc_current_total > 0


def test_closed_loop_localization_by_room_adds_up_and_names_the_rooms(model, spinning, monkeypatch):
    """With a localization that always names room k, k is right every time and every other room
    never; the per-room updates add up to the totals."""
    k = int(model.world.goal_rooms[0])
    monkeypatch.setattr(
        Controller, "predicted_rooms", lambda self: np.full((self.n_robots, 2), k, np.int64)
    )
    res = evaluation.closed_loop(model, 6, seed=4, n_robots=3)
    by_room = res.summary()["closed_loop_localization"]["current_by_room"]
    assert res.loc_current_total > 0 and k in res.loc_current_by_room
    assert sum(v["updates"] for v in by_room.values()) == res.loc_current_total
    assert set(res.loc_current_by_room) == set(model.world.room_ids.tolist())
    for room, v in by_room.items():
        assert v["accuracy"] == (1.0 if int(room) == k else 0.0)
    assert res.loc_current_by_room[k][0] == res.loc_current_correct
    # the spinning robots' scored runs never leave their start room: all of their updates fall
    # in the rooms the runs started in (or the goal rooms the warm-ups drove into)
    starts = {r.start_room for r in res.runs}
    assert starts and set(map(int, by_room)) <= set(model.world.goal_rooms.tolist()) | starts


def test_warmup_driver_is_checked(model):
    with pytest.raises(ConfigError, match="warmup"):
        evaluation.closed_loop(model, 2, warmup="robot")


def test_every_scored_run_starts_in_a_goal_room(model):
    res = evaluation.closed_loop(model, 6, seed=2, n_robots=3)
    goals = model.world.goal_rooms.tolist()
    assert res.runs
    for r in res.runs:
        assert r.start_room in goals and r.rooms[0] == r.start_room
        assert r.goal in goals and r.goal != r.start_room
        if r.completed:
            assert r.rooms[-1] == r.goal


def _bfs_doors(world, goal: int) -> dict[int, int]:
    """Doors from every room to `goal`, by breadth-first search over the world's door list."""
    nbrs: dict[int, set[int]] = {}
    for d in world.doors:
        a, b = d.rooms
        nbrs.setdefault(a, set()).add(b)
        nbrs.setdefault(b, set()).add(a)
    dist, frontier = {goal: 0}, [goal]
    while frontier:
        nxt = []
        for r in frontier:
            for n in nbrs.get(r, ()):
                if n not in dist:
                    dist[n] = dist[r] + 1
                    nxt.append(n)
        frontier = nxt
    return dist


def test_first_wrong_doorway_on_the_paper_examples(e2):
    # Fig. 7: 1 -> 2 -> 5 -> 8 -> 7 is a shortest path; 9 -> 8 -> 7 -> 8 -> 5 -> 4 -> 1 goes
    # wrong at once, by the doorway from 8 into 7
    assert evaluation.first_wrong_doorway(e2, [1, 2, 5, 8, 7], 7) is None
    assert evaluation.first_wrong_doorway(e2, [9, 8, 7, 8, 5, 4, 1], 1) == (8, 7)
    assert evaluation.first_wrong_doorway(e2, [1, 2, 5, 6, 3, 2, 5, 8, 9], 9) == (5, 6)
    assert evaluation.first_wrong_doorway(e2, [3], 9) is None


def test_first_wrong_doorway_agrees_with_a_search_of_the_door_graph(e2):
    rng = np.random.default_rng(5)
    adj = {int(r): [] for r in e2.room_ids}
    for d in e2.doors:
        adj[d.rooms[0]].append(d.rooms[1])
        adj[d.rooms[1]].append(d.rooms[0])
    goals = e2.goal_rooms.tolist()
    for _ in range(300):
        start, goal = rng.choice(goals, size=2, replace=False).tolist()
        rooms = [start]
        while rooms[-1] != goal and len(rooms) < 12:
            rooms.append(int(rng.choice(adj[rooms[-1]])))
        dist = _bfs_doors(e2, goal)
        door = evaluation.first_wrong_doorway(e2, rooms, goal)
        steps = [k for k in range(1, len(rooms)) if dist[rooms[k]] >= dist[rooms[k - 1]]]
        assert door == ((rooms[steps[0] - 1], rooms[steps[0]]) if steps else None)
        if rooms[-1] == goal:
            assert (door is None) == e2.is_shortest(rooms)


def test_wrong_doorways_counts_runs_and_leaves_out_kidnapped_ones(e2):
    def run(rooms, goal, kidnapped_to=0):
        return evaluation.Run(0, rooms[0], goal, rooms, True, False, 0, 10, 10, kidnapped_to)

    runs = [
        run([1, 2, 5, 6, 3, 2, 5, 8, 9], 9),
        run([3, 2, 5, 6, 5, 8, 7], 7),
        run([9, 8, 7, 8, 5, 2, 1], 1),
        run([1, 2, 5, 8, 9], 9),
        run([9, 8, 7, 8, 9], 3, kidnapped_to=7),
    ]
    out = evaluation.wrong_doorways(e2, runs)
    assert out == {"5->6": 2, "8->7": 1}
    assert list(out) == ["5->6", "8->7"]


def test_kidnapping_summary_counts_by_the_room_moved_to():
    def run(kidnapped_to, completed, collisions=0):
        return evaluation.Run(
            0, kidnapped_to, 1, [kidnapped_to], completed, False, collisions, 10, 10, kidnapped_to
        )

    runs = [run(3, True), run(4, False, 2), run(3, False), run(4, True), run(3, True)]
    s = evaluation.ClosedLoopResult(runs=runs).kidnapping_summary()
    assert (s["runs"], s["recovered"], s["collisions"]) == (5, 3, 2)
    assert s["by_room_moved_to"] == {
        "3": {"runs": 3, "recovered": 2},
        "4": {"runs": 2, "recovered": 1},
    }
    assert list(s["by_room_moved_to"]) == ["3", "4"]
    assert evaluation.ClosedLoopResult(runs=[]).kidnapping_summary()["by_room_moved_to"] == {}


def test_is_stuck_needs_the_full_window_within_the_radius():
    rng = np.random.default_rng(0)
    n, r = evaluation.STUCK_STEPS, evaluation.STUCK_CM
    still = 50.0 + rng.uniform(-0.3, 0.3, (n, 2)) * r
    assert evaluation.is_stuck(still)
    assert not evaluation.is_stuck(still[1:])  # shorter than the window
    # long travel before the window does not count; a slow drift of 1.2 radii within it does
    travel = np.column_stack([np.linspace(0.0, 50.0, 3 * n), np.full(3 * n, 50.0)])
    assert evaluation.is_stuck(np.concatenate([travel, still]))
    drift = np.column_stack([np.linspace(50.0, 50.0 + 1.2 * r, n), np.full(n, 50.0)])
    assert not evaluation.is_stuck(drift)


def _stuck_by_poses(res, run) -> bool:
    end = run.start_step + run.steps
    xy = res.poses[run.robot, max(end - evaluation.STUCK_STEPS, 0) : end, :2]
    near = np.linalg.norm(xy - xy[-1], axis=1).max() < evaluation.STUCK_CM
    return not run.completed and len(xy) == evaluation.STUCK_STEPS and bool(near)


@pytest.mark.parametrize(
    ("command", "want"), [((-150.0, 150.0), "stuck"), ((150.0, 250.0), "timeout")]
)
def test_a_timeout_is_stuck_when_the_robot_stays_on_its_spot(model, monkeypatch, command, want):
    """Robots turning on the spot time out stuck; robots driving circles 21 cm across do not."""

    def act(self, readings, goal, true_rooms=None):
        self.t += 1
        return np.tile(command, (self.n_robots, 1))

    monkeypatch.setattr(Controller, "act", act)
    res = evaluation.closed_loop(model, 4, seed=1, n_robots=2, restart=False, warmup="controller")
    assert len(res.runs) == 4
    cats = [r.category() for r in res.runs]
    assert want in cats
    for r, cat in zip(res.runs, cats, strict=True):
        assert r.stuck == _stuck_by_poses(res, r)
        assert cat == ("collision" if r.collisions else "stuck" if r.stuck else "timeout")
    assert res.summary()["failure_categories"].get(want, 0) == cats.count(want)
