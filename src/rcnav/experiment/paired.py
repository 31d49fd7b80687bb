"""Paired comparison of two sets of cell records (`experiment.cells`), seed by seed.

Closed-loop counts vary more between reservoir draws than between most settings, so a variant
is compared with a baseline on the same seeds: a seed's score is its completions over its
drives (the development drive and the held-out ones); the statistics are the mean and standard
error of the per-seed differences, the better / worse seeds and the two-sided sign test.

Record files: the JSON lines of `benchmarks/seeds.py` logs and `benchmarks/records/` (one a
seed, then a totals line that may name the configuration), or a sweep's `cells.jsonl` (one a
(variant, seed), each naming its variant).
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from rcnav.errors import FileFormatError


def json_lines(path: str | Path) -> Iterator[dict]:
    """The JSON objects of a record file, one a line (other lines, and a cut-off last line of an
    interrupted writer, skipped)."""
    with open(path, encoding="utf-8") as f:
        for line in f:
            line = line.strip()
            if line.startswith("{"):
                try:
                    yield json.loads(line)
                except json.JSONDecodeError:
                    continue


def is_cell(d: dict) -> bool:
    """Whether a record line is a cell's (a seed's) rather than a totals line."""
    return isinstance(d.get("seed"), int) and "dev" in d


def load(path: str | Path, variant: str | None = None) -> dict[int, dict]:
    """The cell records of a file by seed (of one `variant` of a sweep's file; None: the lines
    that name no variant, else the file's only variant)."""
    cells = [d for d in json_lines(path) if is_cell(d)]
    names = {d.get("variant") for d in cells}
    if variant is None and len(names) == 1:
        variant = names.pop()
    rows = {d["seed"]: d for d in cells if d.get("variant") == variant}
    if not rows:
        shown = ", ".join(sorted(str(n) for n in names)) or "none"
        raise FileFormatError(f"{path}: no cell of variant {variant!r} (variants: {shown})")
    return rows


def load_config(path: str | Path) -> dict | None:
    """The configuration on a record file's totals line (None: a file without one)."""
    config = None
    for d in json_lines(path):
        if not is_cell(d):
            config = d.get("config", config)
    return config


def config_changes(new: dict, base: dict, prefix: str = "") -> dict[str, list]:
    """Dotted field -> [base value, new value] for every leaf that differs between two configs."""
    out = {}
    for key in sorted(set(new) | set(base)):
        a, b = base.get(key), new.get(key)
        if isinstance(a, dict) and isinstance(b, dict):
            out.update(config_changes(b, a, f"{prefix}{key}."))
        elif a != b:
            out[f"{prefix}{key}"] = [a, b]
    return out


def score(r: dict) -> tuple[int, int, int]:
    """(completed, shortest, runs with a collision) over a record's drives."""
    drives = [r["dev"], *r["held_out"]]
    return tuple(sum(d[i] for d in drives) for i in range(3))


def _summed(scores) -> dict[str, int]:
    """Sums of (completed, shortest, collisions) triples."""
    t = [sum(x[i] for x in scores) for i in range(3)]
    return {"completed": t[0], "shortest": t[1], "collisions": t[2]}


def sign_test(better: int, worse: int) -> float:
    """Two-sided binomial p of `better` against `worse` at probability 1/2."""
    n, k = better + worse, min(better, worse)
    if n == 0:
        return 1.0
    return min(1.0, 2 * sum(math.comb(n, i) for i in range(k + 1)) / 2**n)


def mean_se(values: list[float]) -> tuple[float, float]:
    """Mean and standard error of the mean (nan with fewer than two values)."""
    n = len(values)
    mean = sum(values) / n
    if n < 2:
        return mean, float("nan")
    return mean, math.sqrt(sum((v - mean) ** 2 for v in values) / (n - 1) / n)


def compare(new: dict[int, dict], base: dict[int, dict]) -> dict[str, Any]:
    """Totals and per-seed statistics of `new` against `base` over the seeds both hold ("diffs":
    the completion differences, seed by seed)."""
    seeds = sorted(set(new) & set(base))
    if not seeds:
        raise FileFormatError("the two sets of records have no seed in common")
    for s in seeds:
        if (new[s]["runs"], len(new[s]["held_out"])) != (base[s]["runs"], len(base[s]["held_out"])):
            raise FileFormatError(f"seed {s}: the records' drives differ (runs, held-out drives)")
    a = {s: score(new[s]) for s in seeds}
    b = {s: score(base[s]) for s in seeds}
    diffs = [a[s][0] - b[s][0] for s in seeds]
    mean, se = mean_se(diffs)
    better, worse = sum(d > 0 for d in diffs), sum(d < 0 for d in diffs)
    return {
        "seeds": seeds,
        "runs": sum((1 + len(new[s]["held_out"])) * new[s]["runs"] for s in seeds),
        "new": _summed(a.values()),
        "base": _summed(b.values()),
        "per_seed_mean": round(mean, 3),
        "per_seed_se": None if math.isnan(se) else round(se, 3),
        "better": better,
        "worse": worse,
        "sign_p": round(sign_test(better, worse), 3),
        "diffs": diffs,
        "differing": {s: a[s][0] - b[s][0] for s in seeds if a[s][0] != b[s][0]},
    }
