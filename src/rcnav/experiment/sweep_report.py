"""A sweep's summary: per variant the seeds' means with their standard errors, and the paired
comparison with a baseline (a variant of the sweep or a record file), as JSON and Markdown."""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from rcnav.errors import ConfigError
from rcnav.experiment import paired
from rcnav.experiment.sweep import BASELINE, Cell
from rcnav.fileio import atomic_write_bytes, atomic_write_json

#: per-seed measures of a cell record: name -> (record -> value)
MEASURES = {
    "completed": lambda r: paired.score(r)[0],
    "shortest": lambda r: paired.score(r)[1],
    "collisions": lambda r: paired.score(r)[2],
    "localization": lambda r: r["loc"][0],
    "closed_loop_loc": lambda r: r["closed_loop_loc"],
    "kidnapping": lambda r: _share(r.get("kidnapping")),
    "kidnapping_paper": lambda r: _share(r.get("kidnapping_paper")),
}


def _share(counts: list[int] | None) -> float | None:
    """recovered / runs of a record's kidnapping counts (None: none driven)."""
    return counts[0] / counts[1] if counts and counts[1] else None


def _stat(values: list[float]) -> dict[str, float]:
    mean, se = paired.mean_se(values)
    return {"mean": round(mean, 4), "se": None if math.isnan(se) else round(se, 4)}


def variant_rows(cells: Sequence[Cell], done: dict[str, dict]) -> dict[str, dict[int, dict]]:
    """Variant name -> seed -> record, for the planned cells that have one."""
    out: dict[str, dict[int, dict]] = {}
    for c in cells:
        if c.key in done:
            out.setdefault(c.variant.name, {})[c.seed] = done[c.key]
    return out


def baseline_rows(
    baseline: str, rows: dict[str, dict[int, dict]]
) -> tuple[str, dict[int, dict], dict | None]:
    """(name, records by seed, configuration or None) of `baseline`: a variant's name, or the
    path of a record file (`benchmarks/records/*.jsonl`, a seeds.py log, a sweep's cells)."""
    if baseline in rows:
        return baseline, rows[baseline], None
    path = Path(baseline)
    if path.is_file():
        return path.name, paired.load(path), paired.load_config(path)
    names = ", ".join(rows) or "none"
    raise ConfigError(f"--baseline {baseline!r}: neither a variant ({names}) nor a record file")


def summarize(
    world: str,
    cells: Sequence[Cell],
    done: dict[str, dict],
    baseline: str = BASELINE,
) -> dict[str, Any]:
    """The summary of a sweep's cells: per variant, its measures over its seeds and, for all
    but the baseline, the paired comparison with it (per-seed completion differences)."""
    rows = variant_rows(cells, done)
    base_name, base, base_config = baseline_rows(baseline, rows)
    configs = {c.variant.name: c.variant for c in cells}
    out = []
    for name, by_seed in rows.items():
        seeds = sorted(by_seed)
        entry: dict[str, Any] = {
            "variant": name,
            "sets": dict(configs[name].sets),
            "seeds": seeds,
            "runs_per_seed": (1 + len(by_seed[seeds[0]]["held_out"])) * by_seed[seeds[0]]["runs"],
        }
        for k, f in MEASURES.items():
            values = [v for v in (f(by_seed[s]) for s in seeds) if v is not None]
            if values:
                entry[k] = _stat(values)
        if by_seed is not base:
            entry["paired"] = paired.compare(by_seed, base)
            if base_config is not None:
                mine = configs[name].config.to_dict()
                entry["config_changes"] = paired.config_changes(mine, base_config)
        out.append(entry)
    return {"world": world, "baseline": base_name, "variants": out}


def _pm(stat: dict[str, float], scale: float = 1.0, digits: int = 1) -> str:
    m = stat["mean"] * scale
    if stat["se"] is None:
        return f"{m:.{digits}f}"
    return f"{m:.{digits}f} +- {stat['se'] * scale:.{digits}f}"


def _kidnap_text(v: dict[str, Any]) -> str:
    keys = ("kidnapping", "kidnapping_paper")
    return " / ".join(_pm(v[k], 100, 0) + " %" if k in v else "-" for k in keys)


def summary_markdown(summary: dict[str, Any]) -> str:
    """The summary as a Markdown table, one row a variant (means +- standard error over seeds)."""
    lines = [
        f"# Sweep in {summary['world']}: against {summary['baseline']}",
        "",
        "Per seed, over the development and held-out drives; means +- standard error over the "
        "seeds; the last column is the paired difference in completions a seed (better / worse "
        "seeds, sign test).",
        "",
        "| variant | seeds | runs a seed | completed | shortest | runs with a collision | "
        "localization | closed-loop loc. | kidnapping recovered (random / paper) | "
        "against the baseline |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for v in summary["variants"]:
        p = v.get("paired")
        vs = "(baseline)"
        if p is not None:
            se = "nan" if p["per_seed_se"] is None else f"{p['per_seed_se']:.2f}"
            vs = (
                f"{p['per_seed_mean']:+.2f} +- {se} ({p['better']} / {p['worse']}, "
                f"p {p['sign_p']:.2f})"
            )
        lines.append(
            f"| {v['variant']} | {len(v['seeds'])} | {v['runs_per_seed']} | "
            f"{_pm(v['completed'])} | {_pm(v['shortest'])} | {_pm(v['collisions'])} | "
            f"{_pm(v['localization'], 100, 2)} % | {_pm(v['closed_loop_loc'], 100, 1)} % | "
            f"{_kidnap_text(v)} | {vs} |"
        )
    return "\n".join(lines) + "\n"


def write_summary(out: Path, summary: dict[str, Any]) -> None:
    """OUT/summary.json, OUT/summary.md and the figure OUT/paired.png, each written atomically."""
    from rcnav.experiment.plots import save_figure, sweep_figure

    atomic_write_json(out / "summary.json", summary)
    atomic_write_bytes(out / "summary.md", summary_markdown(summary).encode())
    save_figure(sweep_figure(summary), out / "paired.png")
