"""Command-line interface: `rcnav world check|show`, `generate`, `dataset show`, `reproduce`, ..."""

from __future__ import annotations

import argparse
import dataclasses
import sys
from collections.abc import Callable, Sequence
from typing import Any

from rcnav.configio import parse_assignment
from rcnav.errors import ConfigError, FileFormatError, RcnavError
from rcnav.experiment.closed_loop import WARMUP_DRIVERS
from rcnav.experiment.config import PRESETS


def _world_check(args: argparse.Namespace) -> int:
    from rcnav.env.world import load_world

    print(load_world(args.world).summary())
    return 0


def _world_show(args: argparse.Namespace) -> int:
    from rcnav.env.world import load_world
    from rcnav.experiment.plots import save_figure, world_figure

    world = load_world(args.world)
    path = save_figure(world_figure(world), args.out)
    print(f"wrote {path}")
    return 0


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


class _SetAction(argparse.Action):
    """`--set PATH=VALUE` and its short aliases: (path, value) pairs in command-line order."""

    def __init__(self, *args: Any, path: str | None = None, **kw: Any) -> None:
        self.path = path
        super().__init__(*args, **kw)

    def __call__(self, parser, namespace, values, option_string=None) -> None:
        sets = list(getattr(namespace, "sets", None) or [])
        if self.path is None:
            sets.append(parse_assignment(values))
        else:
            sets.append((self.path, self.const if self.nargs == 0 else values))
        namespace.sets = sets


def experiment_config(args: argparse.Namespace):
    """The configuration the options name: the preset (default: rcnav's defaults), `--config
    FILE`, `--quick`'s sizes, then each `--set` and short alias in command-line order."""
    from rcnav.configio import load_toml, set_path
    from rcnav.experiment.config import ExperimentConfig

    cfg = ExperimentConfig.preset(getattr(args, "preset", None) or "rcnav")
    if getattr(args, "config", None):
        cfg = load_toml(cfg, args.config)
    if getattr(args, "quick", False):
        cfg = cfg.with_quick_sizes()
    for path, value in getattr(args, "sets", None) or []:
        if path == "dtype":  # --dtype: every reservoir
            cfg = dataclasses.replace(cfg, hierarchy=cfg.hierarchy.with_dtype(value))
        else:
            cfg = set_path(cfg, path, value)
    if getattr(args, "seed", None) is not None:
        cfg = dataclasses.replace(cfg, seed=args.seed)
    return cfg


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

    world = load_world(args.world)
    cfg = experiment_config(args)
    rep = reproduce(
        world,
        args.out,
        cfg,
        n_seeds=args.seeds,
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
    from pathlib import Path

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
    from pathlib import Path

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
    from pathlib import Path

    from rcnav.experiment.closed_loop import drive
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


FIGURE_OUT_HELP = "figure file, in the format its suffix names (.png, .pdf, .svg; none: .png)"


def _int_from(lowest: int, what: str, highest: int = 2**63 - 1) -> Callable[[str], int]:
    def parse(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            v = lowest - 1
        if not lowest <= v <= highest:
            shown = text if len(text) <= 40 else f"{text[:20]}...({len(text)} characters)"
            raise argparse.ArgumentTypeError(f"expected {what}, got {shown!r}")
        return v

    return parse


_positive_int = _int_from(1, "a positive integer")
_count = _int_from(0, "an integer >= 0")
_seeds = _int_from(1, "an integer in [1, 10000]", 10_000)
_workers = _int_from(1, "an integer in [1, 256]", 256)
_samples = _int_from(1, "an integer in [1, 20000000]", 20_000_000)
_robots = _int_from(1, "an integer in [1, 1024]", 1024)
_frames = _int_from(0, "an integer in [0, 1000]", 1000)


#: short flags, each an alias of `--set PATH=VALUE`: (flag, path, type or choices, help)
_ALIASES = (
    ("--nav-runs", "nav_runs", _positive_int, "scored navigation runs (default: the paper's)"),
    ("--kidnap-runs", "kidnap_runs", _count, "scored kidnapping runs a protocol (0: none)"),
    ("--kidnap-protocols", "kidnap_protocols", str, "kidnapping protocols, e.g. paper,random"),
    ("--warmup", "warmup", WARMUP_DRIVERS, "who drives the unscored warm-up segments"),
    ("--recovery-rounds", "recovery_rounds", _count, "rounds of supervisor recoveries"),
    ("--recovery-samples", "recovery_samples", _positive_int, "samples of the first round"),
    ("--later-recovery-samples", "later_recovery_samples", _positive_int, "of each later round"),
    ("--nav-robots", "nav_robots", _positive_int, "robots recording the navigation data"),
    ("--loc-units", "hierarchy.loc.n_units", _positive_int, "localization reservoir size"),
    ("--loc-samples", "loc_samples", _positive_int, "localization training samples"),
    ("--nav-samples", "nav_samples", _positive_int, "navigation training samples"),
    ("--nav-members", "nav_members", _positive_int, "navigation draws averaged"),
    ("--memory-units", "memory_units", _positive_int, "memory reservoir size"),
    ("--dtype", "dtype", ("float64", "float32"), "every reservoir's weights and states"),
)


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

Each command's options: rcnav COMMAND --help
"""


class _Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one line (the usage is in --help)."""

    def error(self, message: str):  # type: ignore[override]
        print(f"{self.prog}: error: {message} (see --help)", file=sys.stderr)
        sys.exit(2)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every subcommand."""
    from rcnav.experiment.ablations import ABLATIONS

    p = _Parser(
        prog="rcnav",
        description=DESCRIPTION,
        epilog=EXAMPLES,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument(
        "--version", action="version", version=f"rcnav {package_version()}", help="print version"
    )
    sub = p.add_subparsers(dest="command", required=True)

    world = sub.add_parser("world", help="check or draw a world file").add_subparsers(
        dest="world_command", required=True
    )
    c = world.add_parser("check", help="validate a world and print a summary")
    c.add_argument("world", help="built-in name (e1, e2, e2-symmetric) or path to a TOML file")
    c.set_defaults(func=_world_check)
    s = world.add_parser("show", help="draw walls, rooms, doors and a robot with its sensor rays")
    s.add_argument("world", help="built-in name (e1, e2, e2-symmetric) or path to a TOML file")
    s.add_argument("--out", required=True, help=FIGURE_OUT_HELP)
    s.set_defaults(func=_world_show)

    from rcnav.teacher.recording import PAPER_SIZES

    g = sub.add_parser("generate", help="record supervisor drives into a dataset (.npz + .json)")
    g.add_argument("--world", required=True, help="built-in name or TOML path")
    g.add_argument(
        "--samples",
        type=_samples,
        default=PAPER_SIZES["loc_train"],
        help="control steps to record in all (default: the paper's 500,000)",
    )
    g.add_argument("--seed", type=_count, default=0, help="seed of the drives (default 0)")
    g.add_argument("--robots", type=_robots, default=32, help="robots recorded at once")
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
    d.add_argument("--sequences", type=_seeds, default=2, help="sequences to draw (default 2)")
    d.add_argument(
        "--steps", type=_samples, default=6000, help="first steps of each (default 6000)"
    )
    d.set_defaults(func=_dataset_show)

    def add_config_options(q: argparse.ArgumentParser) -> None:
        q.add_argument(
            "--preset",
            choices=PRESETS,
            default=None,
            help="start from a named configuration: rcnav (the defaults) or paper (the paper's "
            "system as written; docs/decisions.md)",
        )
        q.add_argument(
            "--config",
            metavar="FILE.toml",
            default=None,
            help="start from this configuration file (as `rcnav config show` writes it)",
        )
        q.add_argument(
            "--set",
            action=_SetAction,
            metavar="PATH=VALUE",
            help="set any configuration field, dotted (hierarchy.loc.n_units=400); repeatable, "
            "applied in order after --config; see `rcnav config show`",
        )
        q.add_argument("--quick", action="store_true", help="a small smoke-sized run")
        short = q.add_argument_group("short forms of --set")
        for flag, path, kind, text in _ALIASES:
            extra = {"choices": kind} if isinstance(kind, tuple) else {"type": kind}
            short.add_argument(
                flag,
                action=_SetAction,
                path=path,
                metavar=path.split(".")[-1].upper(),
                help=text,
                **extra,
            )
        short.add_argument(
            "--shared-nav-data",
            action=_SetAction,
            path="member_nav_data",
            nargs=0,
            const="false",
            help="member_nav_data=false: every navigation member on the first recording",
        )

    def add_eval_options(q: argparse.ArgumentParser) -> None:
        q.add_argument(
            "--seed",
            type=_count,
            default=None,
            help="default 0; the root of the run's seed tree: every draw (datasets, reservoirs, "
            "each closed-loop drive) comes from a named child of it",
        )
        q.add_argument("--quiet", action="store_true", help="no progress bars")
        q.add_argument(
            "--workers",
            type=_workers,
            default=None,
            help="processes for the recordings and closed-loop drives (default: one per core; "
            "the results do not depend on it)",
        )

    cs = sub.add_parser("config", help="show the configuration a run uses").add_subparsers(
        dest="config_command", required=True
    )
    show = cs.add_parser(
        "show", help="print the configuration as TOML (resolved for a world with --world)"
    )
    show.add_argument("--world", default=None, help="resolve the per-world choices for it")
    show.add_argument("--bare", action="store_true", help="no field docs as comments")
    show.add_argument("--seed", type=_count, default=None, help="the run's seed (default 0)")
    add_config_options(show)
    show.set_defaults(func=_config_show)

    r = sub.add_parser("reproduce", help="datasets, training, evaluation, report and figures")
    r.add_argument("--world", default="e1", help="built-in name or TOML path (default e1)")
    r.add_argument("--out", required=True, help="output directory")
    r.add_argument("--seeds", type=_seeds, default=1, help="random reservoirs to try")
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
        type=_frames,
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
        type=_count,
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
