"""The navigation task: goals, dwell, time limits, kidnapping, restarts and run records."""

from __future__ import annotations

import numpy as np
import pytest
from independent import door_graph

from rcnav.env.simulator import Simulator
from rcnav.env.task import NavigationTask, TaskRules, time_limit
from rcnav.errors import ConfigError
from rcnav.teacher.supervisor import Supervisor


def drive(world, rules, steps, n_robots=6, seed=0, spin=False, goals=None):
    """Run the task for `steps` steps under the supervisor (or spinning on the spot).

    Returns the task, its runs, and per step the events and the states the events saw.
    """
    sim = Simulator(world, n_robots, seed=seed)
    readings = sim.reset()
    task = NavigationTask(sim, rules, np.random.default_rng(seed + 1), goals=goals)
    task.reset()
    sup = Supervisor(sim.params, seed=seed + 2)
    sup.reset(sim.state, task.goal)
    runs, log = [], []
    for _ in range(steps):
        if spin:
            cmd = np.tile([-100.0, 100.0], (n_robots, 1))
        else:
            cmd = sup.act(sim.state, readings, perturb=False)[0]
        readings = sim.step(cmd)
        before = (sim.state.room.copy(), task.goal.copy())
        ev = task.update()
        if ev.new_goal.any():
            sup.set_goal(np.flatnonzero(ev.new_goal), task.goal[ev.new_goal])
        runs += ev.runs
        log.append((ev, before, sim.state.room.copy(), task.goal.copy(), task.seg_start.copy()))
    return task, runs, log


def test_runs_of_a_good_driver_are_routes_to_their_goals(e1):
    task, runs, log = drive(e1, TaskRules(dwell=20), 4000)
    graph = door_graph(e1)
    assert len(runs) >= 12
    for r in runs:
        assert r.completed and r.goal in e1.goal_rooms.tolist() and r.goal != r.start_room
        assert r.rooms[0] == r.start_room and r.rooms[-1] == r.goal
        assert all(b in graph[a] for a, b in zip(r.rooms, r.rooms[1:], strict=False))
        assert 0 < r.steps <= r.limit
        assert r.shortest == e1.is_shortest(r.rooms)
    # every goal is drawn among the other goal rooms, away from where the segment begins
    for ev, _, room, goal, _ in log:
        for b in np.flatnonzero(ev.new_goal):
            assert goal[b] != room[b] and goal[b] in e1.goal_rooms
    assert int(task.segment.sum()) == 6 + sum(int(ev.new_goal.sum()) for ev, *_ in log)


def test_a_goal_is_kept_for_the_dwell(e1):
    """A new goal comes `dwell` + 1 steps after the arrival, the robot still in the room."""
    dwell = 30
    _, runs, log = drive(e1, TaskRules(dwell=dwell), 2500, n_robots=3)
    assert runs
    for r in runs:
        end = r.start_step + r.steps  # the step of the arrival
        ev, _, room, goal, start = log[end + dwell]  # log[k] is step k + 1
        assert ev.new_goal[r.robot] and start[r.robot] == end + dwell + 1
        assert room[r.robot] == r.goal  # the supervisor stayed inside


def test_time_outs_score_once_then_restart_in_a_goal_room(e1):
    """Spinning robots time out at their limit; the restart is fresh and unscored."""
    rules = TaskRules(restart=True, max_steps=40, dwell=5)
    task, runs, log = drive(e1, rules, 200, n_robots=4, spin=True)
    assert sorted(r.robot for r in runs) == [0, 1, 2, 3]  # one scored run each, the first
    assert all(not r.completed and r.steps == r.limit == 40 for r in runs)
    restarted = sum(int(ev.restarted.sum()) for ev, *_ in log)
    assert restarted == task.restarts >= 4 * 4
    for ev, _, room, _, _ in log:
        assert np.isin(room[ev.restarted], e1.goal_rooms).all()
    assert not task.scored.any()
    with_route = TaskRules(restart=False)
    task, runs, _ = drive(e1, with_route, 1, n_robots=2, spin=True)
    xy = task.sim.state.pose[:, :2]
    assert task.limit[0] > 0 and task.limit[0] == pytest.approx(
        time_limit(e1, xy[0], e1.route(task.rooms(0)[0], int(task.goal[0]))), abs=1
    )


def test_kidnapping_moves_a_scored_robot_elsewhere(e2):
    delay = 7
    _, runs, log = drive(e2, TaskRules(dwell=10, kidnap_delay=delay), 3000)
    kidnaps = 0
    for k, (ev, (before_room, goal_before), room, goal, start) in enumerate(log):
        for b in np.flatnonzero(ev.kidnapped):
            kidnaps += 1
            assert k + 1 - start[b] == delay  # `delay` steps into the segment
            assert room[b] != before_room[b] and room[b] != goal[b]
            assert goal[b] == goal_before[b]  # the goal is kept
    assert kidnaps >= 6
    for r in runs:
        assert r.kidnapped_to and r.rooms[0] == r.kidnapped_to == r.start_room


def test_a_share_of_segments_is_kidnapped_within_the_spread(e2):
    delay, spread = 5, 40
    rules = TaskRules(dwell=10, kidnap_delay=delay, kidnap_share=0.5, kidnap_spread=spread)
    _, runs, log = drive(e2, rules, 6000, n_robots=16)
    for k, (ev, _, _, _, start) in enumerate(log):
        for b in np.flatnonzero(ev.kidnapped):
            assert delay <= k + 1 - start[b] <= delay + spread
    # runs reach their goal faster than the spread's end only now and then: count the runs
    # that lasted past the latest kidnap step, each kidnapped with probability 0.5
    long = [r for r in runs if r.steps > delay + spread]
    kidnapped = sum(bool(r.kidnapped_to) for r in long)
    assert len(long) >= 30 and 0.25 < kidnapped / len(long) < 0.75


def test_recordings_with_kidnaps_jump_between_rooms_and_not_without(e2):
    from rcnav.teacher.recording import record
    from rcnav.teacher.supervisor import SupervisorConfig

    graph = door_graph(e2)

    def jumps(cfg):
        room = record(e2, 8 * 3000, n_robots=8, seed=3, supervisor=cfg).room
        a, b = room[:, :-1].ravel(), room[:, 1:].ravel()
        moved = a != b
        return sum(int(y) not in graph[int(x)] for x, y in zip(a[moved], b[moved], strict=True))

    assert jumps(SupervisorConfig()) == 0
    assert jumps(SupervisorConfig(kidnap_share=1.0, kidnap_spread=200)) >= 4


def test_a_goal_sequence_is_followed_then_the_robot_is_done(e1):
    goals = np.array([[3, 1], [1, 4]])
    task, runs, log = drive(e1, TaskRules(dwell=5), 4000, n_robots=2, goals=goals)
    assert task.done.all()
    assert [r.goal for r in sorted(runs, key=lambda r: (r.robot, r.start_step))] == [3, 1, 1, 4]
    segments = task.segment.copy()
    ev = task.update()
    assert not ev.new_goal.any() and not ev.runs and np.array_equal(task.segment, segments)


def test_warm_up_segments_are_not_scored(e1):
    _, runs, log = drive(e1, TaskRules(dwell=5, warmup=True), 5000, n_robots=2)
    first = {b: min(ev_k for ev_k, (ev, *_) in enumerate(log) if ev.new_goal[b]) for b in (0, 1)}
    assert runs and all(r.start_step >= first[r.robot] + 1 for r in runs)


@pytest.mark.parametrize(
    "kwargs",
    [
        {"dwell": -1},
        {"goal_set": "corners"},
        {"max_steps": 0},
        {"kidnap_delay": True},
        {"kidnap_to": "corridor"},
        {"kidnap_share": 1.5},
        {"kidnap_spread": -1},
    ],
)
def test_bad_rules_are_refused(kwargs):
    with pytest.raises(ConfigError, match="TaskRules"):
        TaskRules(**kwargs)


def test_goal_sequence_must_name_rooms(e1):
    sim = Simulator(e1, 1)
    sim.reset()
    with pytest.raises(ConfigError, match="goals"):
        NavigationTask(sim, goals=[[99]])


def test_the_paper_protocol_puts_the_robot_in_another_goal_room(e1, e2):
    """Fig. 6c: from goal room 3 with the new goal 1, E1's robot can only land in room 2; in
    every world the room is a goal room, neither the goal nor where the run began."""
    sim = Simulator(e1, 1, seed=0)
    sim.reset(rooms=[3])
    task = NavigationTask(sim, TaskRules(kidnap_delay=5, kidnap_to="paper"), goals=[[1]])
    task.reset()
    assert task.kidnap_options(0) == [2]
    random = NavigationTask(sim, TaskRules(kidnap_delay=5), goals=[[1]])
    random.reset()
    assert set(random.kidnap_options(0)) == set(e1.room_ids.tolist()) - {1, 3}
    _, runs, log = drive(e2, TaskRules(dwell=10, kidnap_delay=7, kidnap_to="paper"), 3000)
    assert runs
    for r in runs:
        assert r.kidnapped_to in e2.goal_rooms and r.kidnapped_to != r.goal
        assert r.kidnap_step == 7
    for ev, (before_room, _), room, goal, _ in log:
        for b in np.flatnonzero(ev.kidnapped):
            assert room[b] in e2.goal_rooms and room[b] not in (goal[b], before_room[b])


def test_any_start_scores_runs_from_every_kind_of_room(e2):
    """With `any_start` each scored run follows an unscored segment to a room drawn among all,
    so scored runs begin in intermediate rooms too, always towards another goal room."""
    rules = TaskRules(dwell=5, any_start=True, warmup=True)
    _, runs, log = drive(e2, rules, 8000, n_robots=12)
    assert len(runs) >= 8
    starts = {r.start_room for r in runs}
    assert starts - set(e2.goal_rooms.tolist())  # some start in an intermediate room
    for r in runs:
        assert r.goal in e2.goal_rooms and r.goal != r.start_room
    # scored and unscored segments alternate: no robot scores two runs back to back
    by_robot: dict[int, list] = {}
    for r in runs:
        by_robot.setdefault(r.robot, []).append(r)
    for rs in by_robot.values():
        for a, b in zip(rs, rs[1:], strict=False):
            assert b.start_step > a.start_step + a.steps + 5  # a dwell and a relocation between
