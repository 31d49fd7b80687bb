"""Paired comparison of two `benchmarks/seeds.py` logs: a variant against a baseline, seed by seed.

argv: the variant's log, the baseline's log (for example
`benchmarks/records/e2_defaults_seeds_0-23.jsonl`, `python3 benchmarks/seeds.py e2 0 23 69` of
the defaults, or `e1_defaults_seeds_0-11.jsonl`, `seeds.py e1 0 11`; those of the 0.2.0 draws,
before the seed tree, are in `records/v0.2.0/`: rerun and replace them whenever a default
changes a model, which `tests/test_records.py` catches for a changed configuration). A seed's
score is its completions over its drives (the development drive and the held-out ones); the
seeds in both logs are compared, and must have been driven with the same runs. One line a seed
that differs, then the totals as JSON on the last line: completions, shortest paths and runs
with a collision of each, the mean and standard error of the per-seed differences, better /
worse seeds and the two-sided sign test's p (ties left out), and where both logs' totals lines
name their configurations, the fields that differ ("config_changes": dotted field -> [baseline,
variant]).
"""

import json
import math
import sys


def _json_lines(path: str):
    """The JSON objects of a seeds.py log, one a line (other lines skipped)."""
    with open(path) as f:
        for line in f:
            line = line.strip()
            if line.startswith("{"):
                yield json.loads(line)


def load(path: str) -> dict[int, dict]:
    """The per-seed records of a seeds.py log, by seed (the totals line skipped)."""
    return {
        d["seed"]: d for d in _json_lines(path) if isinstance(d.get("seed"), int) and "dev" in d
    }


def load_config(path: str) -> dict | None:
    """The configuration on a seeds.py log's totals line (None: a log without one)."""
    config = None
    for d in _json_lines(path):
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


def _summed(scores) -> dict:
    """Sums of (completed, shortest, collisions) triples."""
    t = [sum(x[i] for x in scores) for i in range(3)]
    return {"completed": t[0], "shortest": t[1], "collisions": t[2]}


def sign_test(better: int, worse: int) -> float:
    """Two-sided binomial p of `better` against `worse` at probability 1/2."""
    n, k = better + worse, min(better, worse)
    if n == 0:
        return 1.0
    return min(1.0, 2 * sum(math.comb(n, i) for i in range(k + 1)) / 2**n)


def compare(new: dict[int, dict], base: dict[int, dict]) -> dict:
    """Totals and per-seed statistics over the seeds both logs hold."""
    seeds = sorted(set(new) & set(base))
    if not seeds:
        sys.exit("paired.py: the two logs have no seed in common")
    for s in seeds:
        if (new[s]["runs"], len(new[s]["held_out"])) != (base[s]["runs"], len(base[s]["held_out"])):
            sys.exit(f"paired.py: seed {s}: the logs' drives differ (runs, held-out drives)")
    a = {s: score(new[s]) for s in seeds}
    b = {s: score(base[s]) for s in seeds}
    diffs = [a[s][0] - b[s][0] for s in seeds]
    n = len(diffs)
    mean = sum(diffs) / n
    se = math.sqrt(sum((d - mean) ** 2 for d in diffs) / (n - 1) / n) if n > 1 else float("nan")
    better, worse = sum(d > 0 for d in diffs), sum(d < 0 for d in diffs)
    runs = sum((1 + len(new[s]["held_out"])) * new[s]["runs"] for s in seeds)
    return {
        "seeds": seeds,
        "runs": runs,
        "new": _summed(a.values()),
        "base": _summed(b.values()),
        "per_seed_mean": round(mean, 3),
        "per_seed_se": round(se, 3),
        "better": better,
        "worse": worse,
        "sign_p": round(sign_test(better, worse), 3),
        "differing": {s: a[s][0] - b[s][0] for s in seeds if a[s][0] != b[s][0]},
    }


def main() -> None:
    if len(sys.argv) != 3:
        sys.exit("usage: paired.py VARIANT.log BASELINE.log")
    new, base = load(sys.argv[1]), load(sys.argv[2])
    out = compare(new, base)
    configs = load_config(sys.argv[1]), load_config(sys.argv[2])
    if None not in configs:
        out["config_changes"] = config_changes(*configs)
    for s, d in out["differing"].items():
        print(f"seed {s}: {score(new[s])} against {score(base[s])} ({d:+d} completions)")
    print(json.dumps(out))


if __name__ == "__main__":
    main()
