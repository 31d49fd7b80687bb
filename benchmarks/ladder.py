"""The preset ladder: from `--preset paper` to rcnav's defaults, one departure added a rung.

argv: world (e1, e2 or a path), the seeds of the middle rungs (`A-B`, default 0-5), the seeds of
the first and the last rung (default 0-11), the output folder (default `ladder-WORLD`), then
`--runs N` (a drive's runs; default: the world's, 63 in E1 and 23 in E2).

Every rung is trained and driven as `benchmarks/seeds.py` does (the development drive with the
oracle and kidnapping drives, then two held-out drives), on the same reservoir draws at every
rung (the same seeds). One JSON line a (rung, seed) in OUT/cells.jsonl: a cell already there is
not run again, so an interrupted ladder resumes. At the end OUT/ladder.md (one row a rung:
localization, closed-loop localization, completed, shortest, collisions (contact events),
kidnapping, training time, as means over the seeds with their standard error) and
OUT/ladder.png (completion per rung with the seeds' spread); the last line is the table as JSON.
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import numpy as np

from rcnav.configio import set_path
from rcnav.env.world import load_world
from rcnav.experiment.config import ExperimentConfig

sys.path.insert(0, str(Path(__file__).resolve().parent))
from seeds import one_seed  # noqa: E402

#: (rung name, what it adds to the rung before, --set edits): the last rung is the defaults
RUNGS: list[tuple[str, str, list[tuple[str, str]]]] = [
    ("paper", "the paper's system as written (`--preset paper`)", []),
    ("bursts", "perturbation bursts in the demonstrations, masked out", [("perturb", "true")]),
    (
        "nav_tuning",
        "navigation spectral radius 0.5, ridge 10 a 100,000 samples, scaled",
        [
            ("hierarchy.nav.spectral_radius", "0.5"),
            ("hierarchy.nav.ridge", "10"),
            ("scale_nav_ridge", "true"),
        ],
    ),
    (
        "loc_1000",
        "a 1000-unit localization reservoir on 1,000,000 samples (ridge 1e-4)",
        [
            ("hierarchy.loc.n_units", "1000"),
            ("loc_samples", "1000000"),
            ("hierarchy.loc.ridge", "1e-4"),
        ],
    ),
    ("memory", "the navigation's memory reservoir", [("hierarchy.memory.n_units", "800")]),
    (
        "room_trace",
        "a trace of the previous room among the navigation inputs",
        [("hierarchy.room_trace_leak", "0.05")],
    ),
    ("nav_data", "navigation data sized by the routes", [("nav_samples", "auto")]),
    ("fresh_starts", "short supervisor drives from fresh starts", [("start_samples", "30000")]),
    ("recovery", "recovery rounds (auto: 2 in E2, 1 in E1)", [("recovery_rounds", "auto")]),
    (
        "members",
        "navigation members (auto: 2 in E2, 1 in E1) = rcnav's defaults",
        [("nav_members", "auto")],
    ),
]


def rung_configs() -> list[tuple[str, str, ExperimentConfig]]:
    """Each rung's configuration: the paper preset with every edit up to that rung applied."""
    cfg, out = ExperimentConfig.preset("paper"), []
    for name, text, edits in RUNGS:
        for path, value in edits:
            cfg = set_path(cfg, path, value, source="ladder")
        out.append((name, text, cfg))
    return out


def _seeds(text: str) -> list[int]:
    a, _, b = text.partition("-")
    return list(range(int(a), int(b or a) + 1))


def _mean_se(values: list[float]) -> tuple[float, float]:
    v = np.asarray(values, dtype=float)
    se = float(v.std(ddof=1) / math.sqrt(len(v))) if len(v) > 1 else 0.0
    return float(v.mean()), se


def table(cells: list[dict]) -> list[dict]:
    """One row a rung, in ladder order: means and standard errors over its seeds."""
    rows = []
    for name, text, _ in rung_configs():
        mine = [c for c in cells if c["rung"] == name]
        if not mine:
            continue
        runs = mine[0]["runs"]

        def stat(f, mine=mine):
            return _mean_se([f(c) for c in mine])

        rows.append(
            {
                "rung": name,
                "adds": text,
                "seeds": len(mine),
                "runs": runs,
                "localization": stat(lambda c: c["loc"][0]),
                "closed_loop_localization": stat(lambda c: c["closed_loop_loc"]),
                "completed": stat(lambda c: c["dev"][0]),
                "shortest": stat(lambda c: c["dev"][1]),
                "collisions": stat(lambda c: c["dev"][2]),
                "held_out_completed": stat(lambda c: sum(h[0] for h in c["held_out"])),
                "kidnapping_recovered": stat(lambda c: c["kidnapping"][0] / c["kidnapping"][1]),
                "train_s": stat(lambda c: c["train_s"]),
            }
        )
    return rows


def markdown(world: str, rows: list[dict]) -> str:
    def ms(x, pct=False, digits=1):
        m, s = x
        if pct:
            return f"{100 * m:.{digits}f} +- {100 * s:.{digits}f} %"
        return f"{m:.{digits}f} +- {s:.{digits}f}"

    lines = [
        f"# The preset ladder in {world}",
        "",
        "| rung | adds | seeds | localization | closed-loop loc. | completed | shortest | "
        "collisions | held-out completed | kidnapping | training s |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['rung']} | {r['adds']} | {r['seeds']} | {ms(r['localization'], True)} | "
            f"{ms(r['closed_loop_localization'], True)} | {ms(r['completed'])} / {r['runs']} | "
            f"{ms(r['shortest'])} | {ms(r['collisions'])} | "
            f"{ms(r['held_out_completed'])} / {2 * r['runs']} | "
            f"{ms(r['kidnapping_recovered'], True, 0)} | {ms(r['train_s'], digits=0)} |"
        )
    return "\n".join(lines) + "\n"


def figure(path: Path, world: str, rows: list[dict], cells: list[dict]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(9, 4))
    for i, r in enumerate(rows):
        pts = [c["dev"][0] / c["runs"] for c in cells if c["rung"] == r["rung"]]
        ax.scatter(np.full(len(pts), i), pts, color="0.6", s=12, zorder=2)
        m, s = r["completed"]
        ax.errorbar(i, m / r["runs"], yerr=s / r["runs"], fmt="o", color="C0", zorder=3)
    ax.set_xticks(range(len(rows)), [r["rung"] for r in rows], rotation=30, ha="right")
    ax.set_ylabel("completed (development drive)")
    ax.set_ylim(-0.02, 1.02)
    ax.set_title(f"{world}: from the paper's system to rcnav's defaults (mean +- s.e.; seeds grey)")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main() -> None:
    args = [a for a in sys.argv[1:]]
    runs = None
    if "--runs" in args:
        i = args.index("--runs")
        runs = int(args[i + 1])
        del args[i : i + 2]
    world = load_world(args[0] if args else "e1")
    middle = _seeds(args[1] if len(args) > 1 else "0-5")
    ends = _seeds(args[2] if len(args) > 2 else "0-11")
    out = Path(args[3] if len(args) > 3 else f"ladder-{world.name}")
    out.mkdir(parents=True, exist_ok=True)
    log = out / "cells.jsonl"
    cells = [json.loads(x) for x in log.read_text().splitlines()] if log.exists() else []
    done = {(c["rung"], c["seed"]) for c in cells}
    configs = rung_configs()
    assert configs[-1][2] == ExperimentConfig(), "the last rung must be the defaults"
    for k, (name, _, cfg) in enumerate(configs):
        seeds = ends if k in (0, len(configs) - 1) else middle
        n = runs or cfg.resolve(world).nav_runs
        for seed in seeds:
            if (name, seed) in done:
                continue
            cell = {"rung": name, **one_seed(world, seed, n, cfg)}
            cells.append(cell)
            with log.open("a") as f:
                f.write(json.dumps(cell) + "\n")
            print(json.dumps(cell), flush=True)
    rows = table(cells)
    (out / "ladder.md").write_text(markdown(world.name, rows))
    figure(out / "ladder.png", world.name, rows, cells)
    print(json.dumps({"world": world.name, "rows": rows}))


if __name__ == "__main__":
    main()
