"""`RoomNavEnv`: one robot navigating to a goal room, as a Gymnasium environment.

Observation (float64): the 8 IR readings in [0, 1], the goal room one-hot over the world's goal
rooms, and with `true_room` the current room one-hot over all rooms. Action (float32): the two
wheel speeds in [-1, 1], times the robot's top speed (300 steps/s). Reward per step:
`progress_weight` x the decrease of the door-graph geodesic distance to the goal (cm), minus
`collision_penalty` per new contact with a wall, plus `goal_bonus` on reaching the goal room.
Terminated on reaching the goal room; truncated at the evaluation's time limit
(`rcnav.env.task.time_limit`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from rcnav.env.robot import RobotParams, SensorParams
from rcnav.env.world import World
from rcnav.gym import require_gymnasium
from rcnav.gym.core import NavCore, TaskConfig, check_seed
from rcnav.gym.options import task_setup
from rcnav.teacher.supervisor import SupervisorConfig

gym = require_gymnasium()
from gymnasium import spaces  # noqa: E402

RENDER_MODES = ("rgb_array", "human")


def make_spaces(core: NavCore) -> tuple[spaces.Box, spaces.Box]:
    """One env's observation and action spaces."""
    obs = spaces.Box(0.0, 1.0, shape=(core.obs_dim,), dtype=np.float64)
    act = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
    return obs, act


def check_render_mode(render_mode: str | None) -> None:
    """ConfigError unless None or one of RENDER_MODES."""
    from rcnav.errors import ConfigError

    if render_mode is not None and render_mode not in RENDER_MODES:
        raise ConfigError(
            f"render_mode: must be None or one of {RENDER_MODES}, got {render_mode!r}"
        )


class RoomNavEnv(gym.Env):
    """One robot in a room world heading for a goal room (see the module's docstring)."""

    metadata = {"render_modes": list(RENDER_MODES), "render_fps": 31}

    def __init__(
        self,
        world: str | Path | World = "e1",
        render_mode: str | None = None,
        start: str = "random",
        true_room: bool = False,
        progress_weight: float = TaskConfig.progress_weight,
        goal_bonus: float = TaskConfig.goal_bonus,
        collision_penalty: float = TaskConfig.collision_penalty,
        warmup_dwell: int = TaskConfig.warmup_dwell,
        robot: RobotParams | None = None,
        sensors: SensorParams | None = None,
        supervisor: SupervisorConfig | None = None,
    ):
        check_render_mode(render_mode)
        w, cfg = task_setup(
            world,
            start,
            true_room,
            progress_weight,
            goal_bonus,
            collision_penalty,
            warmup_dwell,
            robot,
            sensors,
            supervisor,
        )
        self.core = NavCore(w, 1, cfg)
        self.world = w
        self.observation_space, self.action_space = make_spaces(self.core)
        self.render_mode = render_mode
        self._np_random = self.core.streams[0].task
        self._renderer = None
        self._trail: list[np.ndarray] = []
        self._action = np.zeros((1, 2))

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict]:
        """A new episode (options: start "random" / "goal" / "warmup", room, goal)."""
        check_seed(seed)
        if seed is not None:
            self.core.seed(0, int(seed))
            self._np_random_seed = int(seed)
        self._np_random = self.core.streams[0].task
        info = self.core.reset_env(0, options)
        info.update(self.core.step_info(0))
        self._trail = [self.core.state.pose[0, :2].copy()]
        if self.render_mode == "human":
            self.render()
        return self.core.obs[0].copy(), info

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        """One 32 ms control step under wheel speeds (2,) in [-1, 1]."""
        self._action[0] = np.asarray(action, dtype=np.float64).reshape(2)
        reward, term, trunc = self.core.step(self._action)
        info = self.core.step_info(0)
        if term[0] or trunc[0]:
            info["is_success"] = bool(term[0])
        if self.render_mode is not None:
            self._trail.append(self.core.state.pose[0, :2].copy())
            if self.render_mode == "human":
                self.render()
        return self.core.obs[0].copy(), float(reward[0]), bool(term[0]), bool(trunc[0]), info

    def render(self) -> np.ndarray | None:
        """The current frame (H, W, 3) uint8 in "rgb_array" mode; draws the window in "human"."""
        if self.render_mode is None:
            return None
        if self._renderer is None:
            from rcnav.gym.render import Renderer

            self._renderer = Renderer(
                self.world, self.core.config.robot, human=self.render_mode == "human"
            )
        pose, goal = self.core.state.pose[0], int(self.core.goal[0])
        trail = np.array(self._trail) if self._trail else None
        if self.render_mode == "human":
            self._renderer.show(pose, goal, trail)
            return None
        return self._renderer.frame(pose, goal, trail)

    def close(self) -> None:
        """Close the render window."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
