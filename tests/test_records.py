"""The recorded baselines in benchmarks/records/ and the paired comparison that reads them
(`rcnav.experiment.paired`, behind `benchmarks/paired.py` and `rcnav sweep`)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest
from scipy.stats import binomtest

from rcnav.errors import FileFormatError
from rcnav.experiment import paired
from rcnav.experiment.config import ExperimentConfig

BENCHMARKS = Path(__file__).resolve().parents[1] / "benchmarks"

RECORDS = sorted((BENCHMARKS / "records").glob("*_defaults_*.jsonl"))


def test_there_are_records_of_both_worlds():
    assert {p.name.split("_")[0] for p in RECORDS} >= {"e1", "e2"}


@pytest.mark.parametrize("path", RECORDS, ids=[p.name for p in RECORDS])
def test_a_defaults_record_was_driven_with_todays_defaults(path):
    """A baseline recorded on the defaults must be rerun (`benchmarks/seeds.py`) and replaced when
    a default changes; its totals line names the configuration it was driven with."""
    config = paired.load_config(str(path))
    assert config is not None, f"{path.name}: no configuration on its totals line"
    today = json.loads(json.dumps(ExperimentConfig().to_dict()))
    changed = paired.config_changes(today, config)
    assert not changed, f"{path.name}: defaults changed since it was recorded: {changed}"


@pytest.mark.parametrize("path", RECORDS, ids=[p.name for p in RECORDS])
def test_a_records_totals_line_sums_its_seeds(path):
    rows = paired.load(str(path))
    total = json.loads(path.read_text().splitlines()[-1])
    assert sorted(rows) == total["seeds"]
    assert sum(r["dev"][0] for r in rows.values()) == total["dev"]["completed"]
    assert sum(h[0] for r in rows.values() for h in r["held_out"]) == total["held_out"]["completed"]


def test_sign_test_matches_the_binomial_test():
    for better, worse in ((13, 3), (0, 6), (6, 3), (4, 11), (5, 5), (1, 0)):
        want = binomtest(better, better + worse, 0.5).pvalue
        assert paired.sign_test(better, worse) == pytest.approx(want, rel=1e-9)
    assert paired.sign_test(0, 0) == 1.0


def _row(seed: int, dev: int, held: tuple[int, int], runs: int = 10) -> dict:
    return {
        "seed": seed,
        "runs": runs,
        "dev": [dev, dev, 0],
        "held_out": [[h, h, 0] for h in held],
    }


def test_compare_pairs_the_seeds_both_logs_hold():
    base = {s: _row(s, 10, (10, 10)) for s in range(4)}
    new = {0: _row(0, 9, (10, 10)), 1: _row(1, 10, (10, 10)), 2: _row(2, 10, (10, 10))}
    new[5] = _row(5, 0, (0, 0))  # not in the baseline: left out
    out = paired.compare(new, base)
    assert out["seeds"] == [0, 1, 2] and out["runs"] == 90
    assert out["new"]["completed"] == 89 and out["base"]["completed"] == 90
    assert (out["better"], out["worse"], out["differing"]) == (0, 1, {0: -1})
    diffs = [-1, 0, 0]
    mean = sum(diffs) / 3
    assert out["per_seed_mean"] == round(mean, 3)
    se = math.sqrt(sum((d - mean) ** 2 for d in diffs) / 2 / 3)
    assert out["per_seed_se"] == round(se, 3)


def test_compare_refuses_logs_driven_differently():
    base = {0: _row(0, 10, (10, 10))}
    with pytest.raises(FileFormatError, match="drives differ"):
        paired.compare({0: _row(0, 20, (20, 20), runs=20)}, base)
    with pytest.raises(FileFormatError, match="no seed in common"):
        paired.compare({3: _row(3, 10, (10, 10))}, base)


def test_config_changes_name_the_dotted_fields_that_differ():
    base = json.loads(json.dumps(ExperimentConfig().to_dict()))
    new = json.loads(json.dumps(base))
    new["hierarchy"]["room_scaling"] = 0.75
    new["kidnap_runs"] = 24
    assert paired.config_changes(new, base) == {
        "hierarchy.room_scaling": [1.0, 0.75],
        "kidnap_runs": [12, 24],
    }
    assert paired.config_changes(base, base) == {}
