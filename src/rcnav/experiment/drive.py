"""One RC-HC drive from a start room to a goal room, step by step (`rcnav drive`)."""

from __future__ import annotations

import numpy as np

from rcnav.env.simulator import Simulator
from rcnav.env.task import NavigationTask, TaskRules
from rcnav.errors import ConfigError
from rcnav.experiment.closed_loop import GOAL_DWELL, DriveRecord
from rcnav.parallel import one_blas_thread
from rcnav.rchc.controller import Controller
from rcnav.rchc.model import RCHC
from rcnav.seeds import SeedTree
from rcnav.teacher.supervisor import Supervisor


@one_blas_thread
def drive(
    model: RCHC,
    start: int,
    goal: int,
    seed: int | SeedTree = 0,
    warmup: bool = True,
    max_steps: int | None = None,
) -> dict:
    """One RC-HC drive from room `start` to room `goal`.

    With `warmup`, the supervisor first drives the robot from another goal room into `start`
    while the controller only listens (its reservoirs update, its commands are ignored), so the
    slow localization reservoir is warm when RC-HC takes over. Returns poses (T, 3) from the
    take-over, the rooms visited, whether the goal was reached, steps, collisions and the
    drive step by step (`record`, a `DriveRecord` from the take-over on).
    ConfigError if `start` is no room of the world, `goal` no goal room, or they are the same.
    """
    world = model.world
    if start not in world.room_ids:
        raise ConfigError(f"drive: world {world.name!r} has no room {start} (start)")
    if goal not in world.goal_rooms:
        raise ConfigError(
            f"drive: goal {goal} is not one of world {world.name!r}'s goal rooms "
            f"{world.goal_rooms.tolist()}"
        )
    if start == goal:
        raise ConfigError(f"drive: start and goal are the same room ({goal})")
    tree = SeedTree.of(seed)
    rng = tree.child("task").generator()
    sim = Simulator(world, 1, seed=tree.child("simulator").sequence())
    ctrl = Controller(model, 1)
    sup = None
    if warmup:
        others = world.goal_rooms[world.goal_rooms != start]
        first = int(rng.choice(others)) if others.size else start
        readings = sim.reset(rooms=[first])
        goals = [start, goal]
    else:
        readings = sim.reset(rooms=[start])
        goals = [goal]
    task = NavigationTask(sim, TaskRules(dwell=GOAL_DWELL, warmup=warmup), rng, goals=[goals])
    task.reset()
    if warmup:
        sup = Supervisor(sim.params, seed=tree.child("supervisor").sequence())
        sup.reset(sim.state, task.goal)
    poses, sensors, true_rooms, predicted, contacts = [], [], [], [], []
    c0, driving = 0, False

    def keep() -> None:
        st = sim.state
        poses.append(st.pose[0].copy())
        sensors.append(readings[0].copy())
        true_rooms.append((int(st.room[0]), int(st.prev_room[0])))
        predicted.append(ctrl.predicted_rooms()[0])
        contacts.append(int(st.collisions[0]) - c0)

    def take_over() -> None:
        nonlocal c0, driving
        c0, driving = int(sim.state.collisions[0]), True
        if max_steps:
            task.limit[0] = max_steps
        keep()

    if not warmup:
        take_over()
    run = None
    while run is None:
        cmd = ctrl.act(readings, task.goal)
        if not driving:  # the warm-up and its dwell: the controller only listens
            cmd = sup.act(sim.state, readings, perturb=False)[0]
        readings = sim.step(cmd)
        ev = task.update()
        if ev.runs:
            run = ev.runs[0]
            keep()
        elif driving:
            keep()
        elif ev.new_goal[0]:
            take_over()
    reached = run.completed
    record = DriveRecord(
        poses=np.array(poses),
        sensors=np.array(sensors),
        rooms=np.array(true_rooms, dtype=np.int64).reshape(-1, 2),
        predicted=np.array(predicted, dtype=np.int64),
        collisions=np.array(contacts, dtype=np.int64),
        start=start,
        goal=goal,
        reached=bool(reached),
        dt=sim.params.robot.dt,
    )
    return {
        "poses": record.poses,
        "record": record,
        "rooms": run.rooms,
        "reached": bool(reached),
        "steps": run.steps,
        "seconds": run.steps * sim.params.robot.dt,
        "collisions": run.collisions,
        "shortest": run.shortest,
    }
