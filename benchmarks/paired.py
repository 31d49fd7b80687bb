"""Paired comparison of two `benchmarks/seeds.py` logs: a variant against a baseline, seed by seed
(`rcnav.experiment.paired`; `rcnav sweep --baseline RECORD` makes the same comparison).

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
import sys

from rcnav.errors import RcnavError
from rcnav.experiment.paired import compare, config_changes, load, load_config, score


def main() -> None:
    if len(sys.argv) != 3:
        sys.exit("usage: paired.py VARIANT.log BASELINE.log")
    try:
        new, base = load(sys.argv[1]), load(sys.argv[2])
        out = compare(new, base)
    except RcnavError as e:
        sys.exit(f"paired.py: {e}")
    out.pop("diffs")
    configs = load_config(sys.argv[1]), load_config(sys.argv[2])
    if None not in configs:
        out["config_changes"] = config_changes(*configs)
    for s, d in out["differing"].items():
        print(f"seed {s}: {score(new[s])} against {score(base[s])} ({d:+d} completions)")
    print(json.dumps(out))


if __name__ == "__main__":
    main()
