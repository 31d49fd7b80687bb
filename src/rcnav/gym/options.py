"""The env's constructor options shared by the single and the vector env."""

from __future__ import annotations

from pathlib import Path

from rcnav.env.robot import RobotParams, SensorParams
from rcnav.env.world import World, load_world
from rcnav.gym.core import TaskConfig
from rcnav.teacher.supervisor import SupervisorConfig


def task_setup(
    world: str | Path | World,
    start: str,
    true_room: bool,
    progress_weight: float,
    goal_bonus: float,
    collision_penalty: float,
    warmup_dwell: int,
    robot: RobotParams | None,
    sensors: SensorParams | None,
    supervisor: SupervisorConfig | None,
) -> tuple[World, TaskConfig]:
    """The world (a built-in name, a TOML path or a World) and the task settings."""
    w = world if isinstance(world, World) else load_world(world)
    cfg = TaskConfig(
        start=start,
        true_room=true_room,
        progress_weight=progress_weight,
        goal_bonus=goal_bonus,
        collision_penalty=collision_penalty,
        warmup_dwell=warmup_dwell,
        robot=robot or RobotParams(),
        sensors=sensors or SensorParams(),
        supervisor=supervisor or SupervisorConfig(),
    )
    return w, cfg
