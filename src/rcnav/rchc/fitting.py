"""The navigation readout's least-squares sums, kept by whoever trains (a recovery round adds a
dataset to them and solves again, without recomputing the earlier datasets' states)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING

import numpy as np

from rcnav.errors import ConfigError
from rcnav.esn.readout import RidgeAccumulator
from rcnav.parallel import one_blas_thread

if TYPE_CHECKING:
    from rcnav.rchc.model import RCHC
    from rcnav.teacher.recording import Dataset


class NavigationFit:
    """Sums of the navigation readout's ridge regression over a growing list of datasets, one
    set of sums per navigation member (each of its own states), for one model.

    Adding datasets one by one in order and solving gives the readout of one fit over them all,
    bit for bit. The sums describe the model as it was when they began: a changed localization
    readout or reservoir is refused.
    """

    def __init__(self, model: RCHC, oracle: bool = False) -> None:
        self.model, self.oracle = model, oracle
        K = model.config.nav_members
        self.accs = [RidgeAccumulator(model.nav_features // K, 2) for _ in range(K)]
        self.datasets: list[Dataset] = []
        self._parts = self._fit_parts()

    def _fit_parts(self) -> tuple:
        """What the sums depend on besides the data: settings and modules."""
        m = self.model
        loc = () if self.oracle else (m.loc, m.loc_readout)
        return (m.config, m.nav, m.mem, *loc)

    def _check(self) -> None:
        if not all(a is b for a, b in zip(self._parts, self._fit_parts(), strict=True)):
            raise ConfigError(
                "navigation sums: the model changed since they began (refit localization first, "
                "then start a new NavigationFit)"
            )

    @one_blas_thread
    def add(
        self, datasets: Sequence[Dataset], features: Mapping[Dataset, np.ndarray] | None = None
    ) -> None:
        """Add each dataset's navigation states and targets; `features`: for datasets that the
        model's controller drove, the [x_nav; x_mem] (B, T // d_nav, nav_features) it computed
        (`Controller.navigation_features`), used instead of running the reservoirs again."""
        self._check()
        if features and self.oracle:
            raise ConfigError("navigation features of a drive are not the oracle's (true rooms)")
        m = self.model
        K = m.config.nav_members
        columns = m.member_columns() if K > 1 else [slice(None)]
        max_speed = m.dataset_max_speed((self.datasets or list(datasets))[0])
        cfg = m.config.nav
        d = cfg.d_t
        sl = slice(d - 1, None, d)
        for data in datasets:
            states = None if features is None else features.get(data)
            if states is None:
                loc = (
                    m.true_loc(data.room, data.prev_room)
                    if self.oracle
                    else m.held_loc(data.sensors)
                )
                u = m.nav_inputs(data.sensors[:, sl], m.nav_rooms(loc[:, sl]), data.goal[:, sl])
                states = m.nav_states(u)
            B, T = data.sensors.shape[:2]
            if states.shape != (B, T // d, m.nav_features):
                raise ConfigError(
                    f"navigation features: need shape {(B, T // d, m.nav_features)} for a "
                    f"dataset of {B} sequences of {T} steps, got {states.shape}"
                )
            Y = data.command[:, sl] / max_speed
            mask = ~data.perturbed[:, sl]
            washout = min(cfg.washout, max(states.shape[1] - 1, 0))
            for acc, c in zip(self.accs, columns, strict=True):
                acc.add(states[..., c], Y, mask=mask, washout=washout)
            self.datasets.append(data)

    @one_blas_thread
    def solve(self) -> dict:
        """Set the model's navigation readout from the sums so far; {"samples": rows}."""
        self._check()
        if not self.datasets:
            raise ConfigError("navigation sums: no dataset added")
        self.model.set_navigation_readout(self.accs, self.datasets[0])
        return {"samples": int(self.accs[0].weight_sum[0])}
