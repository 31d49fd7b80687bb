"""`benchmarks/ladder.py`: from the paper preset to the defaults, one departure a rung."""

from __future__ import annotations

import sys
from pathlib import Path

from rcnav.experiment.config import ExperimentConfig

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import ladder  # noqa: E402


def test_the_ladder_runs_from_the_paper_preset_to_the_defaults_a_change_a_rung():
    rungs = ladder.rung_configs()
    assert rungs[0][2] == ExperimentConfig.preset("paper")
    assert rungs[-1][2] == ExperimentConfig()
    names = [name for name, _, _ in rungs]
    assert len(set(names)) == len(names)
    for (_, _, before), (name, _, after) in zip(rungs, rungs[1:], strict=False):
        assert after != before, name


def test_the_table_averages_each_rungs_seeds():
    cells = [
        {
            "rung": "paper",
            "seed": s,
            "runs": 10,
            "loc": [0.9, 0.9],
            "closed_loop_loc": 0.8,
            "dev": [c, c, 0],
            "held_out": [[c, c, 0], [c, c, 0]],
            "kidnapping": [1, 2],
            "train_s": 5.0,
        }
        for s, c in ((0, 4), (1, 6))
    ]
    (row,) = ladder.table(cells)
    assert row["rung"] == "paper" and row["seeds"] == 2
    assert row["completed"] == (5.0, 1.0)  # mean 5, standard error 1
    assert row["held_out_completed"][0] == 10.0
    assert "| paper |" in ladder.markdown("e1", [row])
