"""A trained RC-HC model as a policy on the env's observations (needs no Gymnasium)."""

from __future__ import annotations

import numpy as np

from rcnav.env.robot import RobotParams
from rcnav.errors import ConfigError
from rcnav.rchc.controller import Controller
from rcnav.rchc.model import RCHC, world_sensor_count

#: the controller's state arrays, per robot (batch-first)
_STATE = ("x_loc", "x_nav", "x_mem", "loc_out", "loc_raw", "command", "trace")


class RCHCPolicy:
    """RC-HC (`RCHC` + `Controller`) driving `n_envs` envs: `act(obs, info)` -> actions (N, 2).

    Pass the info of the call that returned `obs` (reset or step): an env whose info says it
    started an episode (`start_room`) has its reservoir states zeroed, and with a warm-up start
    the controller first listens to the warm-up's observations (`warmup_obs`), as in the
    evaluation. Observations must come from an env of the model's world.
    """

    def __init__(self, model: RCHC, n_envs: int, max_speed: float | None = None):
        self.model, self.n_envs = model, int(n_envs)
        self.controller = Controller(model, self.n_envs)
        self.goals = model.world.goal_rooms
        self.n_sensors = world_sensor_count()
        self.max_speed = float(max_speed or RobotParams().max_speed)

    def _split(self, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        s, G = self.n_sensors, len(self.goals)
        obs = np.asarray(obs, dtype=np.float64).reshape(self.n_envs, -1)
        if obs.shape[1] < s + G:
            raise ConfigError(
                f"obs: expected at least {s + G} columns (readings, goal one-hot), got "
                f"{obs.shape[1]}"
            )
        return np.ascontiguousarray(obs[:, :s]), self.goals[np.argmax(obs[:, s : s + G], axis=1)]

    def _starts(self, info: dict | None) -> tuple[list[int], list[np.ndarray | None]]:
        """The envs that started an episode, and their warm-up observations (or None)."""
        if not info or "start_room" not in info:
            return [], []
        if self.n_envs == 1 and np.ndim(info["start_room"]) == 0:
            return [0], [info.get("warmup_obs")]
        envs = np.flatnonzero(info.get("_start_room", np.ones(self.n_envs, dtype=bool)))
        warm = info.get("warmup_obs")
        warm_mask = info.get("_warmup_obs", np.zeros(self.n_envs, dtype=bool))
        return [int(i) for i in envs], [
            warm[i] if warm is not None and warm_mask[i] else None for i in envs
        ]

    def start(self, envs: list[int], warmups: list[np.ndarray | None] | None = None) -> None:
        """Envs `envs` start episodes: zero their states, then listen to their warm-ups (T, obs).

        Each warm-up is heard on the controller's clock, as if it had listened all along: it
        ends in the update phase the controller is in now. Warm-ups ending in the same phase
        are run side by side, each env's states taken at the end of its own.
        """
        ctrl = self.controller
        ctrl.reset(np.asarray(envs, dtype=np.int64))
        warmups = warmups or [None] * len(envs)
        warm = [(e, np.asarray(w, dtype=np.float64)) for e, w in zip(envs, warmups, strict=True)]
        warm = [(e, w) for e, w in warm if w.ndim == 2 and len(w)]
        cfg = self.model.config
        period = int(np.lcm(cfg.loc.d_t, cfg.nav.d_t))
        phase = np.array([(ctrl.t - len(w)) % period for _, w in warm], dtype=np.int64)
        for p in np.unique(phase):
            self._listen([warm[k] for k in np.flatnonzero(phase == p)], int(p))

    def _listen(self, warm: list[tuple[int, np.ndarray]], t0: int) -> None:
        """Run warm-ups [(env, (T, obs))] from clock `t0`; copy each env's final states."""
        ctrl, s, G = self.controller, self.n_sensors, len(self.goals)
        ends = np.array([len(w) for _, w in warm])
        T = int(ends.max())
        # each warm-up padded with its last row to the longest one
        pad = np.stack([np.concatenate([w, np.repeat(w[-1:], T - len(w), 0)]) for _, w in warm])
        readings = np.ascontiguousarray(pad[:, :, :s])
        goals = self.goals[np.argmax(pad[:, :, s : s + G], axis=2)]
        listener = Controller(self.model, len(warm))
        listener.t = t0
        for t in range(T):
            listener.act(readings[:, t], goals[:, t])
            for k in np.flatnonzero(ends == t + 1):
                for name in _STATE:
                    a = getattr(ctrl, name)
                    if a is not None:
                        a[warm[k][0]] = getattr(listener, name)[k]

    def act(self, obs: np.ndarray, info: dict | None = None) -> np.ndarray:
        """Actions (N, 2) float32 in [-1, 1] for observations (N, obs_dim) (or (obs_dim,))."""
        envs, warmups = self._starts(info)
        if envs:
            self.start(envs, warmups)
        readings, goal = self._split(obs)
        cmd = self.controller.act(readings, goal)
        out = np.clip(cmd / self.max_speed, -1.0, 1.0).astype(np.float32)
        return out if np.ndim(obs) > 1 else out[0]
