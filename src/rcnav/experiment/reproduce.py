"""The paper's experiment end to end: datasets -> two-stage training -> evaluation -> report."""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from rcnav.env.world import World
from rcnav.errors import ConfigError
from rcnav.experiment.ablations import ABLATIONS, ablation_row, ablation_totals, run_ablations
from rcnav.experiment.config import ExperimentConfig
from rcnav.experiment.evaluation import evaluate
from rcnav.experiment.report import FIGURES, REPORT_FILES, markdown_report, write_figures
from rcnav.experiment.training import train
from rcnav.fileio import atomic_write_bytes, atomic_write_json, writable_dir
from rcnav.rchc.model import RCHC


def reproduce(
    world: World,
    out_dir: str | Path,
    cfg: ExperimentConfig,
    n_seeds: int = 1,
    progress: bool = False,
    figures: bool = True,
    ablations: Sequence[str] = (),
    workers: int | None = None,
) -> dict[str, Any]:
    """Run the whole experiment; write report.json, report.md, figures and the model to out_dir.

    `workers`: processes for the recordings and the closed-loop drives of each seed (default:
    one per available core); the results do not depend on it.

    Each variant named in `ablations` (keys of `rcnav.ablations.ABLATIONS`) is trained and
    evaluated too, on the same seeds as the defaults, and compared with them seed by seed.
    """
    # (the ablation table trains and evaluates through this module)

    unknown = [a for a in ablations if a not in ABLATIONS]
    if unknown:
        raise ConfigError(
            f"ablations: unknown variant(s) {', '.join(map(repr, unknown))}; "
            f"known: {', '.join(ABLATIONS)}"
        )
    for name in ablations:  # each variant's configuration refused before any work
        try:
            ABLATIONS[name][1](cfg)
        except ConfigError as e:
            raise ConfigError(
                f"ablations: {name!r} does not apply to this configuration: {e}"
            ) from e
    cfg.resolve(world)  # every field and the resources checked before any work
    out = Path(out_dir)
    start_output_dir(out)
    t0 = time.perf_counter()
    per_seed = []
    first: dict[str, Any] = {}
    for k in range(n_seeds):
        scfg = dataclasses.replace(cfg, seed=cfg.seed + k)
        tr = train(
            world,
            scfg,
            progress=progress,
            workers=workers,
        )
        rep, raw = evaluate(
            tr.model,
            scfg,
            tr.test_set,
            progress=progress,
            seed=scfg.seed,
            perturbed_test_set=tr.test_set_perturbed,
            workers=workers,
        )
        rep["timings"] = {**tr.timings, **rep["timings"]}
        per_seed.append(rep)
        if k == 0:
            first = {"train": tr, "raw": raw}
    report = {
        "world": world.name,
        "world_source": world.source,
        "world_sha256": world.sha256,
        "seed": cfg.seed,
        **per_seed[0],
        "config": first["train"].config.to_dict(),
    }
    if n_seeds > 1:
        keys = {
            "localization.current_accuracy": lambda r: r["localization"]["current_accuracy"],
            "localization.previous_accuracy": lambda r: r["localization"]["previous_accuracy"],
            "navigation.shortest_path_rate": lambda r: (
                r["navigation"]["shortest_path"] / max(r["navigation"]["runs"], 1)
            ),
            "navigation.completion_rate": lambda r: (
                r["navigation"]["completed"] / max(r["navigation"]["runs"], 1)
            ),
            "navigation.runs": lambda r: r["navigation"]["runs"],
            "navigation.collisions": lambda r: r["navigation"]["collisions"],
        }
        report["seeds"] = {
            "seeds": [cfg.seed + k for k in range(n_seeds)],
            "values": {name: [f(r) for r in per_seed] for name, f in keys.items()},
        }
    if ablations:
        baseline = [ablation_row({**r, "seed": cfg.seed + k}) for k, r in enumerate(per_seed)]
        report["ablations_baseline"] = ablation_totals(baseline)
        report["ablations"] = run_ablations(
            world,
            cfg,
            ablations,
            n_seeds=n_seeds,
            progress=progress,
            baseline=baseline,
            workers=workers,
        )
    model_path = first["train"].model.save(
        out / "model.npz", {"experiment": first["train"].config.to_dict()}
    )
    report["model"] = model_path.name
    report["model_size"] = model_size(first["train"].model)
    report["wall_time_s"] = time.perf_counter() - t0
    if figures:
        report["figures"] = write_figures(out, world, first["train"].model, first["raw"])
    for name in set(FIGURES) - set(report.get("figures", [])):
        (out / name).unlink(missing_ok=True)  # an earlier run's, which this report does not show
    atomic_write_json(out / "report.json", report)
    atomic_write_bytes(out / "report.md", markdown_report(report).encode())
    return report


#: the model a reproduction writes
MODEL_FILES = ("model.npz", "model.json")


def start_output_dir(out: Path) -> None:
    """Create `out`, check that files can be written there (before hours of work), and remove an
    earlier run's report, model and figures: until this run writes its report (last), the folder
    holds nothing of a run that `evaluate` could take for this one's."""
    writable_dir(out)
    for name in (*REPORT_FILES, *MODEL_FILES, *FIGURES):
        (out / name).unlink(missing_ok=True)


def model_size(model: RCHC) -> dict[str, int]:
    """The trained model's sizes: reservoir units, the navigation's inputs, the members."""
    return {
        "localization_units": model.loc.n_units,
        "localization_outputs": 2 * model.world.n_rooms,
        "navigation_units": model.nav.n_units,
        "navigation_inputs": model.nav.n_inputs,
        "memory_units": 0 if model.mem is None else model.mem.n_units,
        "navigation_members": model.config.nav_members,
    }
