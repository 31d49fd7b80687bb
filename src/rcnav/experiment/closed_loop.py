"""Evaluation: localization accuracy on datasets, and closed-loop navigation and kidnapping runs.

Closed-loop protocol (the same for every evaluation): each robot starts at a random pose in a
random goal room and first makes one *warm-up segment* to a random other goal room, which is not
scored (the slow localization reservoir needs ~1,000 steps of driving): the supervisor drives it,
and its dwell in the goal room, while the controller only listens (its reservoirs update, its
commands are ignored), as in `drive`; the first scored run begins where the supervisor hands over
(`warmup="controller"`: the controller drives the warm-up too). On reaching a goal room
the robot keeps its goal for `dwell` steps (it drives into the room), or until it leaves the room
again if that comes first, then gets a new goal room, drawn at random among the other goal rooms:
each such route segment, from that goal room, is one scored run. A robot whose segment times out
(a failed run or a failed warm-up) starts afresh by the same rule (`restart`): it is moved to a
random pose in a random goal room, its reservoir states are zeroed and it begins a new warm-up
segment. So every scored run starts in a goal room, as in the paper
(its E2 runs never start in intermediate rooms), and a failure does not strand the next run
where it ended. A run is *completed* if the robot reaches the goal room within its time limit
(3x the doorway-to-doorway path length at 70 % of top speed, plus 20 s), *shortest* if the rooms
it visited form a shortest path of the door graph, and its collisions are the contact events
during the run. In kidnapping runs the robot is moved, `kidnap_delay` steps after its new goal
was given, to a random pose in a random room that is neither its current room nor the goal; the
run counts as recovered if the robot then reaches the goal within the limit.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from rcnav.env.simulator import Simulator
from rcnav.env.task import NavigationTask, Run, TaskRules
from rcnav.env.world import World
from rcnav.errors import ConfigError
from rcnav.esn.resample import downsample
from rcnav.parallel import one_blas_thread
from rcnav.progress import progress_bar
from rcnav.rchc.controller import Controller
from rcnav.rchc.model import RCHC
from rcnav.seeds import SeedTree
from rcnav.teacher.recording import Dataset
from rcnav.teacher.supervisor import Supervisor, SupervisorConfig

#: steps a robot keeps its goal after entering the goal room before it gets the next one
GOAL_DWELL = 150
#: a timed-out run is "stuck" when the robot stayed within STUCK_CM of its final position over
#: the run's last STUCK_STEPS steps (32 s): stopped, dithering or turning on the spot
STUCK_STEPS = 1000
STUCK_CM = 5.0
#: who drives the warm-up segments of `closed_loop`
WARMUP_DRIVERS = ("supervisor", "controller")
#: steps after a new goal at which a kidnapping run's robot is moved (about one second)
KIDNAP_DELAY = 30


@dataclass
class DriveRecord:
    """One robot's drive step by step (T steps): what an animation of it shows.

    Row i is the state after step i of the drive: pose (T, 3) [x cm, y cm, heading rad], the
    sensor readings there (T, 8), the true (current, previous) room (T, 2), the controller's
    latest predicted (current, previous) room (T, 2) and the contact events so far (T,).
    """

    poses: np.ndarray
    sensors: np.ndarray
    rooms: np.ndarray
    predicted: np.ndarray
    collisions: np.ndarray
    start: int
    goal: int
    reached: bool
    dt: float

    @property
    def n_steps(self) -> int:
        """Rows T."""
        return len(self.poses)


@dataclass
class ClosedLoopResult:
    """Scored runs, closed-loop localization counts and the full trajectories (B, T, 3).

    With `closed_loop(keep_trace=True)` also every step's readings (B, T, 8), true rooms
    (B, T, 2) and contact counts (B, T), for `run_record`.
    """

    runs: list[Run]
    loc_previous_correct: int = 0
    loc_previous_total: int = 0
    poses: np.ndarray = field(default_factory=lambda: np.zeros((0, 0, 3)))
    predicted: np.ndarray = field(default_factory=lambda: np.zeros((0, 0, 2), dtype=np.int64))
    restarts: int = 0
    # localization updates of the scored runs by true current room {room id: (right, updates)}
    loc_current_by_room: dict[int, tuple[int, int]] = field(default_factory=dict)
    sensors: np.ndarray | None = None
    true_rooms: np.ndarray | None = None
    collisions: np.ndarray | None = None
    loc_period: int = 1
    dt: float = 0.032

    def run_record(self, run: Run) -> DriveRecord:
        """A scored run's steps (those of `runs_figure`), needs `closed_loop(keep_trace=True)`."""
        if self.sensors is None or self.true_rooms is None or self.collisions is None:
            raise ConfigError("run_record: the drive kept no trace (closed_loop keep_trace=True)")
        b, sl = run.robot, slice(run.start_step, run.start_step + run.steps)
        # row i is the state after step i + 1; the predictions change every loc_period steps
        upd = np.arange(sl.start + 1, sl.stop + 1) // self.loc_period - 1
        pred = np.where((upd >= 0)[:, None], self.predicted[b, np.clip(upd, 0, None)], 0).astype(
            np.int64
        )
        before = self.collisions[b, sl.start - 1] if sl.start else 0
        return DriveRecord(
            poses=self.poses[b, sl],
            sensors=self.sensors[b, sl],
            rooms=self.true_rooms[b, sl],
            predicted=pred,
            collisions=self.collisions[b, sl] - before,
            start=run.start_room,
            goal=run.goal,
            reached=run.completed,
            dt=self.dt,
        )

    @property
    def loc_current_correct(self) -> int:
        """Updates of the scored runs whose predicted current room was right."""
        return sum(right for right, _ in self.loc_current_by_room.values())

    @property
    def loc_current_total(self) -> int:
        """Localization updates of the scored runs."""
        return sum(n for _, n in self.loc_current_by_room.values())

    def summary(self) -> dict:
        """Counts for the report."""
        runs = self.runs
        cats: dict[str, int] = {}
        for r in runs:
            cats[r.category()] = cats.get(r.category(), 0) + 1
        return {
            "runs": len(runs),
            "completed": sum(r.completed for r in runs),
            "shortest_path": sum(r.completed and r.shortest for r in runs),
            "collisions": sum(r.collisions for r in runs),
            "runs_with_collision": sum(r.collisions > 0 for r in runs),
            "failure_categories": cats,
            "restarts": self.restarts,
            "closed_loop_localization": {
                "current_accuracy": self.loc_current_correct / max(self.loc_current_total, 1),
                "previous_accuracy": self.loc_previous_correct / max(self.loc_previous_total, 1),
                "current_by_room": {
                    str(room): {"accuracy": right / n, "updates": n}
                    for room, (right, n) in self.loc_current_by_room.items()
                    if n
                },
            },
            "per_route": _per_route(runs),
        }

    def kidnapping_summary(self) -> dict:
        """A kidnapping drive: runs, recovered, collisions, by the room moved to, and the steps
        from the kidnap until the predicted room is right again and until the goal (median,
        90th percentile)."""
        by_room: dict[str, dict[str, int]] = {}
        for r in sorted(self.runs, key=lambda r: r.kidnapped_to):
            d = by_room.setdefault(str(r.kidnapped_to), {"runs": 0, "recovered": 0})
            d["runs"] += 1
            d["recovered"] += int(r.completed)
        kidnapped = [r for r in self.runs if r.kidnapped_to]
        return {
            "runs": len(self.runs),
            "recovered": sum(r.completed for r in self.runs),
            "collisions": sum(r.collisions for r in self.runs),
            "by_room_moved_to": by_room,
            "relocalized": sum(r.relocalized >= 0 for r in kidnapped),
            "steps_to_relocalize": _quantiles(
                [r.relocalized for r in kidnapped if r.relocalized >= 0]
            ),
            "steps_to_goal": _quantiles(
                [r.steps - r.kidnap_step for r in kidnapped if r.completed]
            ),
        }


def _quantiles(steps: list[int]) -> dict[str, float] | None:
    """Median and 90th percentile of step counts; None if there are none."""
    if not steps:
        return None
    q = np.percentile(np.asarray(steps, dtype=np.float64), [50, 90])
    return {"median": float(q[0]), "p90": float(q[1]), "n": len(steps)}


def _per_route(runs: list[Run]) -> dict[str, dict[str, int]]:
    out: dict[str, dict[str, int]] = {}
    for r in runs:
        key = f"{r.start_room}->{r.goal}"
        d = out.setdefault(key, {"runs": 0, "completed": 0, "shortest": 0})
        d["runs"] += 1
        d["completed"] += int(r.completed)
        d["shortest"] += int(r.completed and r.shortest)
    return dict(sorted(out.items()))


def first_wrong_doorway(world: World, rooms: Sequence[int], goal: int) -> tuple[int, int] | None:
    """The first doorway (from, into) of a visited room sequence that brings it no closer to
    `goal` in doors, or None if every doorway does."""
    idx = world.room_index(np.asarray(rooms, dtype=np.int64))
    g = world.room_index(np.array([goal]))[0]
    for k in range(1, len(idx)):
        if world.hops[idx[k], g] >= world.hops[idx[k - 1], g]:
            return int(rooms[k - 1]), int(rooms[k])
    return None


def wrong_doorways(world: World, runs: Sequence[Run]) -> dict[str, int]:
    """How many runs first left a shortest path by each doorway, "from->into", commonest first.

    Kidnapped runs are left out (their room sequence jumps where the robot was moved).
    """
    counts: dict[str, int] = {}
    for r in runs:
        if r.kidnapped_to:
            continue
        door = first_wrong_doorway(world, r.rooms, r.goal)
        if door is not None:
            key = f"{door[0]}->{door[1]}"
            counts[key] = counts.get(key, 0) + 1
    return dict(sorted(counts.items(), key=lambda kv: (-kv[1], kv[0])))


@one_blas_thread
def localization_accuracy(model: RCHC, data: Dataset, washout: int | None = None) -> dict:
    """Accuracy of the predicted current / previous room on a dataset (at the localization rate).

    The first `washout` localization steps of each sequence (default: the module's) are skipped;
    previous-room accuracy counts only steps where the previous room is defined. Also reports how
    many errors fall within 50 control steps of a true room change.
    """
    d = model.config.loc.d_t
    washout = model.config.loc.washout if washout is None else washout
    pred = model.predict_rooms(data.sensors)
    n = pred.shape[1]
    room, prev = (downsample(a, d, axis=1)[:, :n] for a in (data.room, data.prev_room))
    sl = slice(min(washout, n - 1), None)
    pred, room, prev = pred[:, sl], room[:, sl], prev[:, sl]
    cur_ok = pred[..., 0] == room
    prev_def = prev > 0
    prev_ok = (pred[..., 1] == prev) & prev_def
    # distance (in control steps) to the nearest room change, per localization sample
    change = np.zeros_like(data.room, dtype=bool)
    change[:, 1:] = data.room[:, 1:] != data.room[:, :-1]
    near = np.zeros_like(change)
    for b in range(change.shape[0]):
        idx = np.flatnonzero(change[b])
        if idx.size:
            t = np.arange(change.shape[1])
            k = np.searchsorted(idx, t)
            dist = np.minimum(
                np.abs(t - idx[np.clip(k - 1, 0, idx.size - 1)]),
                np.abs(idx[np.clip(k, 0, idx.size - 1)] - t),
            )
            near[b] = dist <= 50
    near_s = downsample(near, d, axis=1)[:, :n][:, sl]
    err = ~cur_ok
    return {
        "current_accuracy": float(cur_ok.mean()),
        "previous_accuracy": float(prev_ok.sum() / max(prev_def.sum(), 1)),
        "samples": int(cur_ok.size),
        "current_errors": int(err.sum()),
        "current_errors_near_transition": int((err & near_s).sum()),
        "trace": {
            "true": room[0],
            "pred": pred[0, :, 0],
            "true_prev": prev[0],
            "pred_prev": pred[0, :, 1],
        },
    }


def is_stuck(xy: np.ndarray) -> bool:
    """Whether a run's last positions (T, 2) span STUCK_STEPS steps within STUCK_CM of the last."""
    xy = np.asarray(xy, dtype=np.float64)[-STUCK_STEPS:]
    return len(xy) == STUCK_STEPS and bool(np.linalg.norm(xy - xy[-1], axis=1).max() < STUCK_CM)


@one_blas_thread
def closed_loop(
    model: RCHC,
    n_runs: int,
    seed: int | SeedTree = 0,
    n_robots: int | None = None,
    oracle: bool = False,
    kidnap: bool = False,
    dwell: int = GOAL_DWELL,
    kidnap_delay: int = KIDNAP_DELAY,
    kidnap_to: str = "random",
    any_start: bool = False,
    restart: bool = True,
    progress: bool = False,
    desc: str = "closed loop",
    bar_position: int | None = None,
    warmup: str = "supervisor",
    supervisor: SupervisorConfig | None = None,
    keep_trace: bool = False,
) -> ClosedLoopResult:
    """Drive robots with the trained RC-HC until `n_runs` route segments are scored.

    `warmup`: who drives the warm-up segments, "supervisor" (`supervisor`'s steering, default
    settings if None, no perturbation bursts) or "controller". `bar_position` is the line of
    the progress bar, for drives shown at once. `keep_trace`: keep every step's readings,
    true rooms and contact counts too (`ClosedLoopResult.run_record`).
    """
    if warmup not in WARMUP_DRIVERS:
        raise ConfigError(f"closed_loop warmup: must be one of {WARMUP_DRIVERS}, got {warmup!r}")
    checks = [("n_runs", n_runs, 1)] + ([] if isinstance(seed, SeedTree) else [("seed", seed, 0)])
    if n_robots is not None:
        checks.append(("n_robots", n_robots, 1))
    for name, v, least in checks:
        if not (isinstance(v, int | np.integer) and not isinstance(v, bool) and v >= least):
            raise ConfigError(f"closed_loop {name}: must be an integer >= {least}, got {v!r}")
    world = model.world
    B = int(n_robots or min(n_runs, 16))
    quota = np.full(B, n_runs // B)
    quota[: n_runs % B] += 1
    tree = SeedTree.of(seed)
    sim = Simulator(world, B, seed=tree.child("simulator").sequence())
    readings = sim.reset()
    ctrl = Controller(model, B, oracle=oracle)
    rules = TaskRules(
        dwell=dwell,
        restart=restart,
        warmup=True,
        kidnap_delay=kidnap_delay if kidnap else None,
        kidnap_to=kidnap_to,
        any_start=any_start,
    )
    task = NavigationTask(sim, rules, tree.child("task").generator())
    task.reset()
    sup = None
    warm = np.zeros(B, dtype=bool)
    if warmup == "supervisor":
        sup = Supervisor(sim.params, supervisor, seed=tree.child("supervisor").sequence())
        sup.reset(sim.state, task.goal)
        warm[:] = True
    done = np.zeros(B, dtype=np.int64)
    runs: list[Run] = []
    poses, preds = [], []
    trace: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
    prev_ok = prev_n = 0
    # current room, per true current room (world.room_ids order): right predictions, updates
    room_ok = np.zeros(world.n_rooms, dtype=np.int64)
    room_n = np.zeros(world.n_rooms, dtype=np.int64)
    # room for every scored run to time out and be followed by failed and good warm-ups; a
    # model that fails more often than that scores fewer runs (`summary()["runs"]`)
    max_steps = int(task.limit.max() * (4 * (n_runs // B + 1) + 4) + 10_000)
    bar = progress_bar(
        total=n_runs, desc=desc, disable=not progress, unit="run", position=bar_position
    )
    dl = model.config.loc.d_t
    # per robot: the step of its last kidnap (-1: none in this run), the steps until its
    # predicted current room was right again (-1: not yet)
    kidnap_t = np.full(B, -1, dtype=np.int64)
    reloc = np.full(B, -1, dtype=np.int64)
    t = 0
    while (done < quota).any() and t < max_steps:
        true_rooms = np.column_stack([sim.state.room, sim.state.prev_room])
        cmd = ctrl.act(readings, task.goal, true_rooms)
        if warm.any():
            cmd = np.where(warm[:, None], sup.act(sim.state, readings, perturb=False)[0], cmd)
        readings = sim.step(cmd)
        t += 1
        poses.append(sim.state.pose.copy())
        if keep_trace:
            st = sim.state
            trace.append(
                (readings.copy(), np.column_stack([st.room, st.prev_room]), st.collisions.copy())
            )
        if t % dl == 0:
            pr = ctrl.predicted_rooms()
            preds.append(pr)
            live = task.scored & (done < quota)
            # the rooms cover the free space: no index is -1 (bincount would raise)
            idx = world.room_index(sim.state.room[live])
            right = pr[live, 0] == sim.state.room[live]
            room_ok += np.bincount(idx, weights=right, minlength=world.n_rooms).astype(np.int64)
            room_n += np.bincount(idx, minlength=world.n_rooms)
            pdef = live & (sim.state.prev_room > 0)
            prev_ok += int(((pr[:, 1] == sim.state.prev_room) & pdef).sum())
            prev_n += int(pdef.sum())
            back = (kidnap_t >= 0) & (reloc < 0) & (pr[:, 0] == sim.state.room)
            reloc[back] = t - kidnap_t[back]
        ev = task.update()
        kidnap_t[ev.kidnapped] = t
        reloc[ev.kidnapped] = -1
        for run in ev.runs:
            b = run.robot
            if run.kidnapped_to:
                run.relocalized = int(reloc[b])
                kidnap_t[b] = reloc[b] = -1
            if done[b] >= quota[b]:
                continue
            n = min(run.steps, STUCK_STEPS)
            run.stuck = not run.completed and is_stuck([p[b, :2] for p in poses[-n:]])
            runs.append(run)
            done[b] += 1
            bar.update(1)
            if any_start and done[b] == quota[b]:
                task.done[b] = True  # it takes no more (start, goal) pairs from the cycle
        if ev.restarted.any():
            # a fresh start, as at t = 0: zero reservoir states and a warm-up segment
            ctrl.reset(np.flatnonzero(ev.restarted))
            if sup is not None:
                sup.state.last_command[ev.restarted] = 0
        if sup is not None and ev.new_goal.any():
            # the supervisor heads for the new goals; an unscored segment is a warm-up, its own
            sup.set_goal(np.flatnonzero(ev.new_goal), task.goal[ev.new_goal])
            warm[ev.new_goal] = ~task.scored[ev.new_goal]
    bar.close()
    runs.sort(key=lambda run: (run.robot, run.start_step))
    return ClosedLoopResult(
        runs=runs,
        loc_previous_correct=prev_ok,
        loc_previous_total=prev_n,
        poses=np.stack(poses, axis=1) if poses else np.zeros((B, 0, 3)),
        predicted=np.stack(preds, axis=1) if preds else np.zeros((B, 0, 2), dtype=np.int64),
        restarts=task.restarts,
        loc_current_by_room={
            int(r): (int(k), int(n))
            for r, k, n in zip(world.room_ids, room_ok, room_n, strict=True)
        },
        **(_stacked_trace(trace) if keep_trace else {}),
        loc_period=dl,
        dt=sim.params.robot.dt,
    )


def _stacked_trace(trace: list[tuple[np.ndarray, ...]]) -> dict[str, np.ndarray]:
    """The per-step (readings, true rooms, contact counts) as (B, T, ...) arrays."""
    return {
        name: np.stack([step[k] for step in trace], axis=1)
        for k, name in enumerate(("sensors", "true_rooms", "collisions"))
    }
