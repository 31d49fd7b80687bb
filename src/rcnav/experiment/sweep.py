"""Sweeps: a grid of settings over many seeds, each (variant, seed) cell a task on Ray or on
local worker processes, resumable, summarized against a baseline seed by seed.

A cell is `experiment.cells.run_cell`: one BLAS thread, one core, its own seed tree, so its
record is the same wherever and in whatever order it runs. Each finished cell is appended at
once to OUT/cells.jsonl (the key names the world, the configuration, the seed and the runs), so
an interrupted sweep loses only the cells that were running and a rerun of the same command runs
only the cells not yet there. At the end: OUT/summary.json, OUT/summary.md and the figure
OUT/paired.png (`experiment.sweep_report`).
"""

from __future__ import annotations

import dataclasses
import hashlib
import itertools
import json
import os
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

from rcnav.env.world import World
from rcnav.errors import ConfigError
from rcnav.experiment.cells import run_cell
from rcnav.experiment.config import ExperimentConfig, set_setting
from rcnav.experiment.paired import is_cell, json_lines
from rcnav.parallel import available_cores, confined, stop_pool, worker_pool
from rcnav.progress import note, progress_bar

#: the variant with the common settings alone (no grid value): the default baseline
BASELINE = "defaults"
#: fields a sweep sets itself, cell by cell
_OWN_FIELDS = {"seed": "--seeds", "nav_runs": "--runs"}
#: where a sweep writes its cells
CELLS = "cells.jsonl"
SWEEP_EXTRA = 'pip install "rcnav[sweep]"'


@dataclasses.dataclass(frozen=True)
class Variant:
    """One configuration of a sweep: its name, its grid assignments, the configuration."""

    name: str
    sets: tuple[tuple[str, str], ...]
    config: ExperimentConfig


@dataclasses.dataclass(frozen=True)
class Cell:
    """One (variant, seed) of a sweep and the key its record is stored under."""

    variant: Variant
    seed: int
    runs: int
    key: str


def seed_range(text: str) -> list[int]:
    """`K` -> seeds 0 to K-1; `A-B` -> seeds A to B."""
    first, sep, last = text.strip().partition("-")
    try:
        lo, hi = (int(first), int(last)) if sep else (0, int(first) - 1)
    except ValueError:
        lo, hi = 0, -1
    if lo < 0 or hi < lo or hi - lo >= 10_000:
        raise ConfigError(
            f"--seeds: expected K (seeds 0 to K-1) or A-B (A <= B, at most 10000), got {text!r}"
        )
    return list(range(lo, hi + 1))


def seed_span(text: str, seed: int | None) -> tuple[int | None, int]:
    """`rcnav reproduce --seeds` K or A-B, with its `--seed` -> (first seed, None: --seed's;
    how many)."""
    seeds = seed_range(text)
    if "-" not in text:
        return None, len(seeds)
    if seed is not None and seed != seeds[0]:
        raise ConfigError(f"--seeds {text} names its first seed; --seed {seed} disagrees")
    return seeds[0], len(seeds)


def parse_grid(text: str) -> tuple[str, list[str]]:
    """`PATH=V1,V2,...` -> (PATH, [V1, V2, ...])."""
    path, sep, values = text.partition("=")
    items = [v.strip() for v in values.split(",")]
    if not sep or not path.strip() or not all(items):
        raise ConfigError(f"--grid {text!r}: expected PATH=V1,V2,... (a dotted field path)")
    return path.strip(), items


def _check_own_fields(path: str, flag: str) -> None:
    if path.split(".")[0] in _OWN_FIELDS:
        raise ConfigError(f"{flag} {path}: set by the sweep's {_OWN_FIELDS[path.split('.')[0]]}")


def check_common_sets(paths) -> None:
    """Refuse `--set` of the fields a sweep sets cell by cell (the seed, the runs)."""
    for path in paths:
        _check_own_fields(path, "--set")


def variants(base: ExperimentConfig, grids: Sequence[tuple[str, list[str]]]) -> list[Variant]:
    """The baseline (`base` alone, named "defaults") and every combination of the grids' values,
    each applied to `base` in order; an unknown path or a bad value is refused here."""
    paths = [p for p, _ in grids]
    if len(set(paths)) < len(paths):
        raise ConfigError(f"--grid: a path given twice ({', '.join(paths)})")
    for p in paths:
        _check_own_fields(p, "--grid")
    out = [Variant(BASELINE, (), base)]
    for values in itertools.product(*(v for _, v in grids)) if grids else ():
        sets = tuple(zip(paths, values, strict=True))
        cfg = base
        for path, text in sets:
            cfg = set_setting(cfg, path, text, source="--grid")
        out.append(Variant(" ".join(f"{p}={v}" for p, v in sets), sets, cfg))
    return out


def cell_key(world: World, cfg: ExperimentConfig, seed: int, runs: int) -> str:
    """A short hash of what decides a cell's record: world, configuration, seed and runs."""
    what = {"world": [world.name, world.source], "config": cfg.to_dict(), "seed": seed}
    text = json.dumps({**what, "runs": runs}, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:20]


def plan(world: World, chosen: Sequence[Variant], seeds: Sequence[int], runs: int) -> list[Cell]:
    """Every (variant, seed) cell, seed by seed (so that a sweep stopped early holds paired
    seeds); each configuration is checked for the world first (a bad combination is refused
    before any work)."""
    for v in chosen:
        try:
            v.config.resolve(world)
        except ConfigError as e:
            raise ConfigError(f"variant {v.name!r}: {e}") from None
    return [Cell(v, s, runs, cell_key(world, v.config, s, runs)) for s in seeds for v in chosen]


def done_cells(out: Path) -> dict[str, dict]:
    """The records already in OUT/cells.jsonl, by key."""
    path = out / CELLS
    if not path.exists():
        return {}
    return {d["key"]: d for d in json_lines(path) if is_cell(d) and "key" in d}


def append_record(path: Path, row: dict) -> None:
    """Append one record line and make it durable (a cut-off line before it is ended first)."""
    text = json.dumps(row) + "\n"
    with open(path, "ab+") as f:
        if f.tell() > 0:
            f.seek(-1, os.SEEK_END)
            if f.read(1) != b"\n":
                text = "\n" + text
        f.write(text.encode())
        f.flush()
        os.fsync(f.fileno())


def _cell_job(world: World, cfg: ExperimentConfig, seed: int, runs: int) -> dict:
    """A cell's record, computed on one core and one BLAS thread (any process)."""
    with confined(1):
        return run_cell(world, cfg, seed, runs, workers=1)


def _import_ray(why: str) -> Any:
    try:
        import ray
    except ImportError:
        raise ConfigError(f"{why} needs Ray: {SWEEP_EXTRA}") from None
    return ray


def _here(world: World, cells: list[Cell]) -> Iterator[tuple[Cell, dict]]:
    for c in cells:
        yield c, _cell_job(world, c.variant.config, c.seed, c.runs)


def _local(world: World, cells: list[Cell], workers: int) -> Iterator[tuple[Cell, dict]]:
    """Cells on `workers` forked processes, as they finish."""
    from concurrent.futures import FIRST_COMPLETED, wait

    ex = worker_pool(workers)
    try:
        pending = {ex.submit(_cell_job, world, c.variant.config, c.seed, c.runs): c for c in cells}
        while pending:
            finished, _ = wait(pending, return_when=FIRST_COMPLETED)
            for f in finished:
                yield pending.pop(f), f.result()
    except BaseException:
        stop_pool(ex)
        raise
    finally:
        ex.shutdown()


def _ray(
    world: World, cells: list[Cell], workers: int, address: str | None
) -> Iterator[tuple[Cell, dict]]:
    """Cells as Ray tasks of one CPU each (a local instance, or the cluster at `address`)."""
    ray = _import_ray("--engine ray")
    started = not ray.is_initialized()
    if started:
        where = {"address": address} if address else {"num_cpus": workers}
        ray.init(**where, include_dashboard=False, log_to_driver=False, configure_logging=False)
    task = ray.remote(num_cpus=1, max_retries=0)(_cell_job)
    world_ref = ray.put(world)
    pending = {task.remote(world_ref, c.variant.config, c.seed, c.runs): c for c in cells}
    try:
        while pending:
            ready, _ = ray.wait(list(pending), num_returns=1)
            for ref in ready:
                yield pending.pop(ref), ray.get(ref)
    finally:
        for ref in pending:
            ray.cancel(ref, force=True)
        if started:
            ray.shutdown()


def choose_engine(engine: str, address: str | None) -> str:
    """ "ray" or "local" for an `--engine` of auto, ray or local (auto: Ray where installed)."""
    if engine not in ("auto", "ray", "local"):
        raise ConfigError(f"--engine: expected auto, ray or local, got {engine!r}")
    if address is not None:
        if engine == "local":
            raise ConfigError("--address: a Ray cluster's address; not with --engine local")
        _import_ray("--address")
        return "ray"
    if engine == "auto":
        try:
            import ray  # noqa: F401
        except ImportError:
            return "local"
        return "ray"
    if engine == "ray":
        _import_ray("--engine ray")
    return engine


def run_sweep(
    world: World,
    cells: list[Cell],
    out: Path,
    engine: str = "auto",
    workers: int | None = None,
    address: str | None = None,
    progress: bool = True,
    on_cell: Callable[[Cell, dict], None] | None = None,
) -> dict[str, dict]:
    """Run the cells not yet in OUT/cells.jsonl (each appended as it finishes); all cells'
    records by key. `workers`: local processes or Ray CPUs (default: one per core)."""
    out.mkdir(parents=True, exist_ok=True)
    done = done_cells(out)
    distinct: dict[str, Cell] = {}
    for c in cells:
        distinct.setdefault(c.key, c)
    todo = [c for k, c in distinct.items() if k not in done]
    kind = choose_engine(engine, address)
    n = min(workers or available_cores(), max(len(todo), 1))
    if kind == "local" and engine == "auto":
        note(f"sweep: Ray is not installed ({SWEEP_EXTRA}); cells on {n} local processes")
    same = f" ({len(distinct)} distinct)" if len(distinct) < len(cells) else ""
    note(
        f"sweep: {len(cells)} cells{same}, {len(distinct) - len(todo)} already in {out / CELLS}",
        progress,
    )
    if not todo:
        return done
    if kind == "ray":
        results = _ray(world, todo, n, address)
    else:
        results = _here(world, todo) if n == 1 else _local(world, todo, n)
    bar = progress_bar(total=len(todo), desc="sweep", unit="cell", disable=not progress)
    try:
        for cell, record in results:
            row = {"variant": cell.variant.name, "key": cell.key, **record}
            append_record(out / CELLS, row)
            done[cell.key] = row
            bar.update(1)
            if on_cell is not None:
                on_cell(cell, row)
    finally:
        bar.close()
        results.close()
    return done
