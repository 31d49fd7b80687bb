"""The closed-loop RC-HC controller for a batch of robots (the timing is `rcnav.rchc.model`'s)."""

from __future__ import annotations

import numpy as np

from rcnav.errors import ConfigError
from rcnav.esn.readout import group_argmax, winner_take_all
from rcnav.rchc.model import DEFAULT_MAX_SPEED, RCHC, trace_step


class Controller:
    """Closed-loop RC-HC for B robots: call `act` once per control step with the new readings.

    With `keep_features` it keeps the [x_nav; x_mem] of every navigation update
    (`navigation_features`), what `RCHC.fit_navigation` would compute again for the drive.
    """

    def __init__(
        self, model: RCHC, n_robots: int, oracle: bool = False, keep_features: bool = False
    ):
        if model.nav_readout is None or (model.loc_readout is None and not oracle):
            raise ConfigError("the model is not trained")
        self.model, self.n_robots, self.oracle = model, int(n_robots), oracle
        self._features: list[np.ndarray] | None = [] if keep_features else None
        dt = model.loc.dtype
        self.x_loc = np.zeros((n_robots, model.loc.n_units), dt)
        self.x_nav = np.zeros((n_robots, model.nav.n_units), model.nav.dtype)
        self.x_mem = (
            None if model.mem is None else np.zeros((n_robots, model.mem.n_units), model.mem.dtype)
        )
        self.loc_out = np.zeros((n_robots, 2 * model.world.n_rooms))
        self.loc_raw = np.zeros((n_robots, 2 * model.world.n_rooms))
        self.command = np.zeros((n_robots, 2))
        self.trace = np.zeros((n_robots, model.trace_inputs))
        self.max_speed = float(model.info.get("max_speed", DEFAULT_MAX_SPEED))
        self.t = 0

    def reset(self, robots: np.ndarray) -> None:
        """Zero the reservoir states and held outputs of robots (K,), as at the start."""
        for a in (
            self.x_loc,
            self.x_nav,
            self.x_mem,
            self.loc_out,
            self.loc_raw,
            self.command,
            self.trace,
        ):
            if a is not None:
                a[robots] = 0

    def navigation_features(self) -> np.ndarray:
        """The kept [x_nav; x_mem] of the navigation updates so far, (B, updates, nav_features)."""
        if self._features is None:
            raise ConfigError("the controller keeps no features: create it with keep_features")
        if not self._features:
            return np.zeros((self.n_robots, 0, self.model.nav_features), self.x_nav.dtype)
        return np.stack(self._features, axis=1)

    def predicted_rooms(self) -> np.ndarray:
        """Latest predicted (current, previous) room ids (B, 2); 0 before the first update."""
        if self.t < self.model.config.loc.d_t:
            return np.zeros((self.n_robots, 2), dtype=np.int64)
        return self.model.world.room_ids[group_argmax(self.loc_raw, self.model.room_groups)]

    def act(
        self, readings: np.ndarray, goal: np.ndarray, true_rooms: np.ndarray | None = None
    ) -> np.ndarray:
        """Wheel commands (B, 2) for readings (B, 8) and goal room ids (B,).

        With `oracle`, `true_rooms` (B, 2) (current, previous) replace the predicted rooms.
        """
        m, t = self.model, self.t
        dl, dn = m.config.loc.d_t, m.config.nav.d_t
        if t % dl == dl - 1 and m.loc_readout is not None:
            self.x_loc = m.loc.step(self.x_loc, readings)
            self.loc_raw = m.loc_readout.predict(self.x_loc)
            self.loc_out = winner_take_all(self.loc_raw, m.room_groups)
        if t % dn == dn - 1:
            loc = self.loc_out
            if self.oracle:
                if true_rooms is None:
                    raise ConfigError("oracle controller needs true_rooms")
                loc = m.true_loc(true_rooms[:, 0], true_rooms[:, 1])
            loc = m.room_code(loc)
            if m.trace_inputs:
                R = m.world.n_rooms
                self.trace = trace_step(self.trace, loc[:, R:], m.config.room_trace_leak)
                loc = np.concatenate([loc, self.trace], axis=-1)
            u = m.nav_inputs(readings, loc, goal)
            self.x_nav = m.nav.step(self.x_nav, u)
            x = self.x_nav
            if m.mem is not None:
                self.x_mem = m.mem.step(self.x_mem, u)
                x = np.concatenate([x, self.x_mem], axis=-1)
            if self._features is not None:
                # (a copy: `reset` zeroes rows of the states in place)
                self._features.append(x if m.mem is not None else x.copy())
            y = m.nav_readout.predict(x) * self.max_speed
            self.command = np.clip(y, -self.max_speed, self.max_speed)
        self.t += 1
        return self.command
