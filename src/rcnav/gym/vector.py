"""`RoomNavVectorEnv`: N `RoomNavEnv`s stepped at once on one batched simulator state.

Env i is seeded with `seed + i` (Gymnasium's rule) and draws only from its own generators, so it
gives the rollout of a `RoomNavEnv` reset with that seed. Autoreset is Gymnasium's next-step
mode: the step after an env terminated or was truncated resets it (its action is ignored) and
returns its first observation, reward 0 and the reset's info.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from rcnav.env.robot import RobotParams, SensorParams
from rcnav.env.world import World
from rcnav.errors import ConfigError
from rcnav.gym.core import NavCore, TaskConfig, check_seed
from rcnav.gym.env import check_render_mode, gym, make_spaces
from rcnav.gym.options import task_setup
from rcnav.teacher.supervisor import SupervisorConfig

AutoresetMode, VectorEnv = gym.vector.AutoresetMode, gym.vector.VectorEnv
batch_space = gym.vector.utils.batch_space


class RoomNavVectorEnv(VectorEnv):
    """`num_envs` robots in one world, each with its own episodes (see the module's docstring)."""

    metadata = {
        "render_modes": ["rgb_array"],
        "render_fps": 31,
        "autoreset_mode": AutoresetMode.NEXT_STEP,
    }

    def __init__(
        self,
        num_envs: int = 1,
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
        if render_mode == "human":
            raise ConfigError('render_mode: the vector env renders "rgb_array" frames only')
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
        self.core = NavCore(w, num_envs, cfg)
        self.world = w
        self.num_envs = self.core.n
        self.single_observation_space, self.single_action_space = make_spaces(self.core)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.render_mode = render_mode
        self._np_random = self.core.streams[0].task
        self._autoreset = np.zeros(self.num_envs, dtype=bool)
        self._renderers: list = []

    def reset(
        self, *, seed: int | list[int | None] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict]:
        """Reset every env (or those of `options["reset_mask"]`); env i seeded `seed + i`."""
        n = self.num_envs
        opts = dict(options or {})
        mask = opts.pop("reset_mask", None)
        if mask is None:
            mask = np.ones(n, dtype=bool)
        elif not (isinstance(mask, np.ndarray) and mask.dtype == np.bool_ and mask.shape == (n,)):
            raise ConfigError(f"options['reset_mask']: must be a bool array of shape ({n},)")
        if seed is None or isinstance(seed, int | np.integer):
            check_seed(seed)
            seeds = [None if seed is None else int(seed) + i for i in range(n)]
        else:
            seeds = list(seed)
            if len(seeds) != n:
                raise ConfigError(f"seed: expected {n} seeds, got {len(seeds)}")
            for k, s in enumerate(seeds):
                check_seed(s, f"seed[{k}]")
        infos: dict = {}
        for i in np.flatnonzero(mask):
            if seeds[i] is not None:
                self.core.seed(int(i), int(seeds[i]))
            self._add(infos, self._reset_info(int(i), opts), int(i))
        self._np_random = self.core.streams[0].task
        self._autoreset[mask] = False
        return self.core.obs.copy(), infos

    def _reset_info(self, i: int, options: dict | None) -> dict:
        info = self.core.reset_env(i, options)
        info.update(self.core.step_info(i))
        return info

    def step(
        self, actions: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict]:
        """One control step of every env under actions (N, 2) in [-1, 1]."""
        pending = self._autoreset
        if pending.any():
            reward, term, trunc = self.core.step(actions, active=~pending)
            infos = {}
            for i in np.flatnonzero(pending):
                self._add(infos, self._reset_info(int(i), None), int(i))
            reward[pending] = 0.0
            term[pending] = trunc[pending] = False
        else:
            reward, term, trunc = self.core.step(actions)
            infos: dict = {}
        done = term | trunc
        if done.any():
            infos["is_success"] = term & done
            infos["_is_success"] = done
        self._autoreset = done
        return self.core.obs.copy(), reward, term, trunc, infos

    def _add(self, infos: dict, info: dict, i: int) -> None:
        """Merge env i's info into the batched infos (values (N,), masks `_key`)."""
        n = self.num_envs
        for key, value in info.items():
            if key not in infos:
                if isinstance(value, bool | int | float):
                    infos[key] = np.zeros(n, dtype=type(value))
                else:
                    infos[key] = np.full(n, None, dtype=object)
                infos[f"_{key}"] = np.zeros(n, dtype=bool)
            infos[key][i] = value
            infos[f"_{key}"][i] = True

    def render(self) -> tuple[np.ndarray, ...] | None:
        """One frame (H, W, 3) uint8 per env in "rgb_array" mode."""
        if self.render_mode is None:
            return None
        from rcnav.gym.render import Renderer

        while len(self._renderers) < self.num_envs:
            self._renderers.append(Renderer(self.world, self.core.config.robot))
        st, goal = self.core.state, self.core.goal
        return tuple(r.frame(st.pose[i], int(goal[i])) for i, r in enumerate(self._renderers))

    def close_extras(self, **kwargs: Any) -> None:
        """Drop the renderers."""
        self._renderers = []


__all__ = ["RoomNavVectorEnv", "gym"]
