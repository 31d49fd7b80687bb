"""Command-line interface: `rcnav world check|show|generate`, `generate`, `dataset show`, ..."""

from __future__ import annotations

import argparse
import dataclasses
import sys
from collections.abc import Sequence
from pathlib import Path

from rcnav.cli_args import (
    Parser,
    add_config_options,
    add_eval_options,
    add_sweep_options,
    experiment_config,
    frame_count,
    nonnegative_int,
    robot_count,
    sample_count,
    seed_count,
    seed_spec,
)
from rcnav.cli_world import add_world_commands
from rcnav.errors import ConfigError, FileFormatError, RcnavError


def _generate(args: argparse.Namespace) -> int:
    from rcnav.env.world import load_world
    from rcnav.teacher.recording import record, save_dataset

    world = load_world(args.world)
    data = record(
        world,
        args.samples,
        n_robots=args.robots,
        seed=args.seed,
        perturb=not args.no_perturb,
        progress=not args.quiet,
        desc=f"generate {world.name}",
    )
    path = save_dataset(args.out, data)
    print(
        f"wrote {path} ({data.n_sequences} sequences x {data.n_steps} steps, "
        f"{data.meta['collisions']} collisions, {data.perturbed.mean():.1%} perturbed steps)"
    )
    return 0


def _dataset_show(args: argparse.Namespace) -> int:
    from rcnav.env.world import load_world
    from rcnav.experiment.plots import dataset_figure, save_figure
    from rcnav.teacher.recording import load_dataset

    data = load_dataset(args.dataset)
    if args.world is not None:
        world = load_world(args.world)
    else:
        w = data.meta.get("world")
        if not isinstance(w, dict) or not isinstance(w.get("source"), str):
            raise FileFormatError(f"{args.dataset}: field 'world.source' is missing; pass --world")
        try:
            world = load_world(w["source"])
        except RcnavError as e:
            raise FileFormatError(
                f"{args.dataset}: cannot load the world it was recorded in, field 'world.source' "
                f"({e}); pass --world"
            ) from None
    data.check_world(world, args.dataset)
    path = save_figure(dataset_figure(world, data, args.sequences, args.steps), args.out)
    print(f"wrote {path}")
    return 0


def _config_show(args: argparse.Namespace) -> int:
    from rcnav.configio import to_toml

    cfg = experiment_config(args)
    if args.world is not None:
        from rcnav.env.world import load_world

        cfg = cfg.resolve(load_world(args.world))
    print(to_toml(cfg, docs=not args.bare), end="")
    return 0


def _ablation_names(text: str) -> list[str]:
    """`--ablations` value -> variant names ('all': every one)."""
    from rcnav.experiment.ablations import ABLATIONS

    if text == "all":
        return list(ABLATIONS)
    return [t.strip() for t in text.split(",") if t.strip()]


def _reproduce(args: argparse.Namespace) -> int:
    from rcnav.env.world import load_world
    from rcnav.experiment.reproduce import reproduce
    from rcnav.experiment.sweep import seed_span

    world = load_world(args.world)
    cfg = experiment_config(args)
    first, n_seeds = seed_span(args.seeds, args.seed)
    if first is not None:
        cfg = dataclasses.replace(cfg, seed=first)
    rep = reproduce(
        world,
        args.out,
        cfg,
        n_seeds=n_seeds,
        progress=not args.quiet,
        ablations=_ablation_names(args.ablations),
        workers=args.workers,
    )
    nav, loc = rep["navigation"], rep["localization"]
    print(
        f"{world.name}: localization {100 * loc['current_accuracy']:.2f} % current / "
        f"{100 * loc['previous_accuracy']:.2f} % previous; navigation {nav['shortest_path']}/"
        f"{nav['runs']} shortest, {nav['completed']}/{nav['runs']} completed, "
        f"{nav['collisions']} collisions; wall time {rep['wall_time_s']:.1f} s -> {args.out}"
    )
    return 0


def _load_model(args: argparse.Namespace):
    from rcnav.env.world import load_world
    from rcnav.rchc.model import RCHC

    world = load_world(args.world)
    path = Path(args.model)
    if path.is_dir():
        path = path / "model.npz"
    return RCHC.load(path, world), world


def _evaluate(args: argparse.Namespace) -> int:
    import json

    from rcnav.experiment.evaluation import evaluate

    model, world = _load_model(args)
    cfg = experiment_config(args)
    if args.animate and args.out is None:
        raise ConfigError("--animate: needs --out, the folder to write the animations to")
    if args.animate:
        from rcnav.experiment.animate import start_animation_dir

        start_animation_dir(args.out)
    rep, raw = evaluate(
        model,
        cfg,
        None,
        progress=not args.quiet,
        seed=cfg.seed,
        workers=args.workers,
        keep_trace=bool(args.animate),
    )
    rep.get("navigation", {}).pop("runs_detail", None)
    for block in rep.get("kidnapping", {}).values():
        block.pop("runs_detail", None)
    if args.animate:
        _animate_runs(world, raw["navigation"], args.animate, args.out, not args.quiet)
    if args.json:
        print(json.dumps(rep, indent=2))
    else:
        nav = rep["navigation"]
        kid = "".join(
            f"; kidnapping ({p}) {k['recovered']}/{k['runs']} recovered"
            for p, k in rep.get("kidnapping", {}).items()
        )
        print(
            f"{world.name}: navigation {nav['shortest_path']}/{nav['runs']} shortest, "
            f"{nav['completed']}/{nav['runs']} completed, {nav['collisions']} collisions"
            + kid
            + " (--json: the whole report)"
        )
    return 0


def _animate_runs(world, result, n: int, out: str, progress: bool) -> None:
    """Animations of the first n scored runs of a closed-loop drive: out/run_000.gif, ..."""
    from rcnav.experiment.animate import save_animation
    from rcnav.progress import progress_bar

    runs = result.runs[:n]
    for k, run in enumerate(progress_bar(runs, desc="animate", unit="run", disable=not progress)):
        save_animation(
            world,
            result.run_record(run),
            Path(out) / f"run_{k:03d}.gif",
            title=f"navigation run {k}: room {run.start_room} -> {run.goal}, {run.category()}",
        )
    print(f"wrote {len(runs)} animations to {out}", file=sys.stderr)


def _drive(args: argparse.Namespace) -> int:
    from rcnav.experiment.drive import drive
    from rcnav.experiment.plots import check_figure_path, save_figure, trajectories_figure

    animated = Path(args.out).suffix.lower() in (".gif", ".mp4")
    if animated:
        from rcnav.experiment.animate import check_animation_path, save_animation

        check_animation_path(args.out)
    else:
        try:
            check_figure_path(args.out)
        except ConfigError as e:
            raise ConfigError(f"{e}, or animations as .gif or .mp4") from None
    model, world = _load_model(args)
    res = drive(model, args.start, args.goal, seed=args.seed, warmup=not args.no_warmup)
    title = (
        f"RC-HC drive {args.start} -> {args.goal}: rooms {res['rooms']}, "
        f"{'reached' if res['reached'] else 'not reached'} in {res['steps']} steps"
    )
    if animated:
        path = save_animation(world, res["record"], args.out, title=title)
    else:
        path = save_figure(
            trajectories_figure(world, [res["poses"]], title=title, labels=["RC-HC"]), args.out
        )
    print(
        f"rooms visited {res['rooms']}; goal {'reached' if res['reached'] else 'NOT reached'} "
        f"after {res['steps']} steps ({res['seconds']:.1f} s), "
        f"{res['collisions']} collisions; wrote {path}"
    )
    return 0 if res["reached"] else 1


def _sweep(args: argparse.Namespace) -> int:
    from rcnav.env.world import load_world
    from rcnav.experiment.sweep import (
        CELLS,
        check_common_sets,
        choose_engine,
        parse_grid,
        plan,
        run_sweep,
        seed_range,
        variants,
    )
    from rcnav.experiment.sweep_report import summarize, write_summary
    from rcnav.fileio import writable_dir

    world = load_world(args.world)
    seeds = seed_range(args.seeds)
    check_common_sets(path for path, _ in getattr(args, "sets", None) or [])
    chosen = variants(experiment_config(args), [parse_grid(g) for g in args.grid or []])
    runs = args.runs or chosen[0].config.resolve(world).nav_runs
    names = [v.name for v in chosen]
    if args.baseline not in names:
        if not Path(args.baseline).is_file():
            raise ConfigError(
                f"--baseline {args.baseline!r}: neither a variant ({', '.join(names)}) nor a file"
            )
        if len(chosen) > 1:  # the record stands for the defaults variant
            chosen = chosen[1:]
    cells = plan(world, chosen, seeds, runs)
    choose_engine(args.engine, args.address)
    out = writable_dir(args.out)
    try:
        done = run_sweep(world, cells, out, args.engine, args.workers, args.address, not args.quiet)
    except KeyboardInterrupt:
        print(f"rcnav: finished cells are kept in {out / CELLS}; the same command resumes")
        raise
    summary = summarize(world.name, cells, done, args.baseline)
    summary.update(seeds=seeds, runs=runs)
    write_summary(out, summary)
    for v in summary["variants"]:
        p, c = v.get("paired"), v["completed"]
        vs = f", {p['per_seed_mean']:+.2f} a seed against the baseline" if p else " (baseline)"
        print(f"{v['variant']}: {c['mean']:.1f} of {v['runs_per_seed']} completed a seed{vs}")
    print(f"wrote {out / 'summary.md'}, summary.json, paired.png")
    return 0


FIGURE_OUT_HELP = "figure file, in the format its suffix names (.png, .pdf, .svg; none: .png)"


def package_version() -> str:
    """The installed package's version (its metadata), else the source tree's `__version__`."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("rcnav")
    except PackageNotFoundError:  # run from a source tree that is not installed
        import rcnav

        return rcnav.__version__


DESCRIPTION = (
    "A simulated e-puck robot learns to navigate rooms by imitating a supervisor, with a\n"
    "hierarchy of reservoir-computing networks (RC-HC, Antonelo & Schrauwen)."
)
EXAMPLES = """\
examples:
  # draw a built-in world (e1, e2, e2-symmetric) with a robot and its sensor rays
  rcnav world show e1 --out e1.png
  # a smoke-sized reproduction: datasets, training, evaluation, report.md, figures, model
  rcnav reproduce --world e1 --out runs/e1 --quick
  # watch the trained robot drive from room 1 to room 3 (.png: a still figure)
  rcnav drive --model runs/e1 --world e1 --start 1 --goal 3 --out drive.gif
  # score the saved model in closed loop and animate its first 3 navigation runs
  rcnav evaluate --model runs/e1 --world e1 --quick --animate 3 --out runs/e1/drives
  # a setting over seeds 0-5, each variant paired with the defaults seed by seed
  rcnav sweep --world e1 --seeds 0-5 --grid hierarchy.nav.spectral_radius=0.4,0.6 --out sw

Each command's options: rcnav COMMAND --help
"""


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every subcommand."""
    from rcnav.experiment.ablations import ABLATIONS

    p = Parser(
        prog="rcnav",
        description=DESCRIPTION,
        epilog=EXAMPLES,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument(
        "--version", action="version", version=f"rcnav {package_version()}", help="print version"
    )
    sub = p.add_subparsers(dest="command", required=True)

    add_world_commands(sub, FIGURE_OUT_HELP)

    from rcnav.teacher.recording import PAPER_SIZES

    g = sub.add_parser("generate", help="record supervisor drives into a dataset (.npz + .json)")
    g.add_argument("--world", required=True, help="built-in name or TOML path")
    g.add_argument(
        "--samples",
        type=sample_count,
        default=PAPER_SIZES["loc_train"],
        help="control steps to record in all (default: the paper's 500,000)",
    )
    g.add_argument("--seed", type=nonnegative_int, default=0, help="seed of the drives (default 0)")
    g.add_argument("--robots", type=robot_count, default=32, help="robots recorded at once")
    g.add_argument("--no-perturb", action="store_true", help="no noise-injection bursts")
    g.add_argument(
        "--out",
        required=True,
        help="output .npz (.npz appended to any other name; a .json sidecar is written beside)",
    )
    g.add_argument("--quiet", action="store_true", help="no progress bar")
    g.set_defaults(func=_generate)

    ds = sub.add_parser("dataset", help="inspect datasets").add_subparsers(
        dest="dataset_command", required=True
    )
    d = ds.add_parser("show", help="plot a sample of trajectories on the world, coloured by time")
    d.add_argument("dataset", help="a dataset's .npz (its .json sidecar beside it)")
    d.add_argument("--out", required=True, help=FIGURE_OUT_HELP)
    d.add_argument("--world", default=None, help="world (default: the one the dataset names)")
    d.add_argument("--sequences", type=seed_count, default=2, help="sequences to draw (default 2)")
    d.add_argument(
        "--steps", type=sample_count, default=6000, help="first steps of each (default 6000)"
    )
    d.set_defaults(func=_dataset_show)

    cs = sub.add_parser("config", help="show the configuration a run uses").add_subparsers(
        dest="config_command", required=True
    )
    show = cs.add_parser(
        "show", help="print the configuration as TOML (resolved for a world with --world)"
    )
    show.add_argument("--world", default=None, help="resolve the per-world choices for it")
    show.add_argument("--bare", action="store_true", help="no field docs as comments")
    show.add_argument(
        "--seed", type=nonnegative_int, default=None, help="the run's seed (default 0)"
    )
    add_config_options(show)
    show.set_defaults(func=_config_show)

    r = sub.add_parser("reproduce", help="datasets, training, evaluation, report and figures")
    r.add_argument("--world", default="e1", help="built-in name or TOML path (default e1)")
    r.add_argument("--out", required=True, help="output directory")
    r.add_argument(
        "--seeds",
        type=seed_spec,
        default="1",
        metavar="K|A-B",
        help="random reservoirs to try: K seeds from --seed (default 0) on, or seeds A to B",
    )
    r.add_argument(
        "--ablations",
        nargs="?",
        const="all",
        default="",
        metavar="NAMES",
        help="also train and evaluate ablation variants on the same seeds: all of "
        "them, or a comma-separated list (several times longer); names: " + ", ".join(ABLATIONS),
    )
    add_eval_options(r)
    add_config_options(r)
    r.set_defaults(func=_reproduce)

    e = sub.add_parser("evaluate", help="closed-loop evaluation of a saved model")
    e.add_argument("--model", required=True, help="model directory (or its model.npz)")
    e.add_argument("--world", required=True, help="the model's world: built-in name or TOML path")
    e.add_argument(
        "--animate",
        type=frame_count,
        default=0,
        metavar="N",
        help="animate the first N navigation runs as --out/run_000.gif, ... (default 0: none)",
    )
    e.add_argument("--out", default=None, help="folder for the --animate animations")
    e.add_argument("--json", action="store_true", help="print the whole report as JSON")
    add_eval_options(e)
    add_config_options(e)
    e.set_defaults(func=_evaluate)

    dr = sub.add_parser(
        "drive", help="drive one robot from a start room to a goal; plot or animate it"
    )
    dr.add_argument("--model", required=True, help="model directory (or its model.npz)")
    dr.add_argument("--world", required=True, help="the model's world: built-in name or TOML path")
    dr.add_argument("--start", type=int, required=True, help="room id the robot starts in")
    dr.add_argument(
        "--goal", type=int, required=True, help="one of the world's goal rooms, not --start"
    )
    dr.add_argument(
        "--seed",
        type=nonnegative_int,
        default=0,
        help="seed of the start pose, noise and warm-up (default 0)",
    )
    dr.add_argument(
        "--no-warmup",
        action="store_true",
        help="start cold (the slow localization reservoir then needs time)",
    )
    dr.add_argument(
        "--out",
        required=True,
        help="a figure (.png, .pdf, .svg; none: .png) or an animation of the drive (.gif; .mp4 "
        'with pip install "rcnav[video]")',
    )
    dr.set_defaults(func=_drive)

    sw = sub.add_parser(
        "sweep",
        help="a grid of settings over many seeds, each cell a task (Ray or local processes)",
        description="Train and drive each (variant, seed) cell as benchmarks/seeds.py does (the "
        "development drive and the two held-out drives); cells already in OUT are not run "
        "again. Writes OUT/cells.jsonl, summary.md, summary.json and paired.png.",
    )
    add_sweep_options(sw)
    sw.set_defaults(func=_sweep)

    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the exit code (2 on bad input)."""
    try:
        args = build_parser().parse_args(argv)
        return int(args.func(args) or 0)
    except RcnavError as e:
        print(f"rcnav: error: {e}", file=sys.stderr)
        return 2
    except OSError as e:  # an output path that cannot be written (a file, a directory, no space)
        where = f"{e.filename}: " if e.filename else ""
        print(f"rcnav: error: {where}{e.strerror or e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("rcnav: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
