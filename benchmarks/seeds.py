"""Closed-loop figures over many random reservoirs, as the README's Results quote them.

argv: world (e1, e2 or a path), first seed, last seed, runs a drive (default: the world's
`rcnav reproduce` runs, 63 in E1 and 23 in E2; the README's E2 figures use 69), then any
`PATH=VALUE` to screen a variant, read as `rcnav reproduce --set` reads it (PATH a dotted path
into the configuration, or `memory_units=1600` (the memory reservoir resized, its connections a
unit kept), `hierarchy.memory.leak_rate=0.05`,
`loc_supervisor.goal_set=all`, which starts the unset localization supervisor from the
defaults).

Per seed, one cell of `rcnav.experiment.cells` (`rcnav sweep` runs the same cells, many at
once and resumable): the defaults trained as `rcnav reproduce` trains them, then the
development drive and the two held-out drives; one JSON line a seed (the cell's record). Last
line: JSON of the totals over the seeds, with the overrides and the whole configuration driven
("config", seed and runs aside).
"""

import json
import sys

from rcnav.configio import parse_assignment
from rcnav.env.world import load_world
from rcnav.errors import ConfigError
from rcnav.experiment.cells import run_cell, totals
from rcnav.experiment.config import ExperimentConfig, set_setting


def one_seed(world, seed: int, runs: int, base: ExperimentConfig | None = None) -> dict:
    """Train seed `seed` of `base` (default: the defaults) and drive it: the per-seed record."""
    return run_cell(world, base or ExperimentConfig(), seed, runs)


def configured(args: list[str]) -> tuple[ExperimentConfig, dict]:
    """`PATH=VALUE` arguments, parsed as `rcnav reproduce --set` parses them -> the defaults
    with those fields set, and the overrides as a dict of their texts."""
    cfg, out = ExperimentConfig(), {}
    for arg in args:
        try:
            name, text = parse_assignment(arg)
            if name.split(".")[0] in ("seed", "nav_runs"):
                raise ConfigError(f"{name}: set by the script's arguments")
            cfg = set_setting(cfg, name, text, source="seeds.py")
        except ConfigError as e:  # refused before any work
            sys.exit(f"seeds.py: {arg!r}: {e}")
        try:
            out[name] = json.loads(text)
        except json.JSONDecodeError:
            out[name] = text
    return cfg, out


def main() -> None:
    if len(sys.argv) < 4:
        sys.exit("usage: seeds.py WORLD FIRST_SEED LAST_SEED [RUNS] [FIELD=VALUE ...]")
    world = load_world(sys.argv[1])
    first, last = int(sys.argv[2]), int(sys.argv[3])
    rest = sys.argv[4:]
    runs = int(rest.pop(0)) if rest and "=" not in rest[0] else None
    base, overrides = configured(rest)
    if runs is None:
        runs = base.resolve(world).nav_runs
    rows = []
    for seed in range(first, last + 1):
        rows.append(one_seed(world, seed, runs, base))
        print(json.dumps(rows[-1]), flush=True)
    print(json.dumps({"world": world.name, **overrides, **totals(rows), "config": base.to_dict()}))


if __name__ == "__main__":
    main()
