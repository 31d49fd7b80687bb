"""The command line's options: value parsers, `--set` and its short aliases, and the
configuration they name (`experiment_config`); `rcnav.cli` builds the commands from them."""

from __future__ import annotations

import argparse
import dataclasses
import sys
from collections.abc import Callable
from typing import Any

from rcnav.configio import parse_assignment
from rcnav.experiment.closed_loop import WARMUP_DRIVERS
from rcnav.experiment.config import PRESETS


class Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one line (the usage is in --help)."""

    def error(self, message: str):  # type: ignore[override]
        print(f"{self.prog}: error: {message} (see --help)", file=sys.stderr)
        sys.exit(2)


class SetAction(argparse.Action):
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
    from rcnav.configio import load_toml
    from rcnav.experiment.config import ExperimentConfig, set_setting

    cfg = ExperimentConfig.preset(getattr(args, "preset", None) or "rcnav")
    if getattr(args, "config", None):
        cfg = load_toml(cfg, args.config)
    if getattr(args, "quick", False):
        cfg = cfg.with_quick_sizes()
    for path, value in getattr(args, "sets", None) or []:
        cfg = set_setting(cfg, path, str(value))
    if getattr(args, "seed", None) is not None:
        cfg = dataclasses.replace(cfg, seed=args.seed)
    return cfg


def int_from(lowest: int, what: str, highest: int = 2**63 - 1) -> Callable[[str], int]:
    """An argparse type: integers in [lowest, highest], else an error saying it expected `what`."""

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


def _seed_spec() -> Callable[[str], str]:
    """An argparse type: `--seeds` K or A-B (checked, kept as text)."""

    def parse(text: str) -> str:
        from rcnav.errors import ConfigError
        from rcnav.experiment.sweep import seed_range

        try:
            seed_range(text)
        except ConfigError as e:
            raise argparse.ArgumentTypeError(str(e).removeprefix("--seeds: ")) from None
        return text

    return parse


seed_spec = _seed_spec()
positive_int = int_from(1, "a positive integer")
nonnegative_int = int_from(0, "an integer >= 0")
seed_count = int_from(1, "an integer in [1, 10000]", 10_000)
worker_count = int_from(1, "an integer in [1, 256]", 256)
sample_count = int_from(1, "an integer in [1, 20000000]", 20_000_000)
robot_count = int_from(1, "an integer in [1, 1024]", 1024)
frame_count = int_from(0, "an integer in [0, 1000]", 1000)


def _pair_of(text: str, what: str, example: str, kind: Callable[[str], Any]) -> tuple:
    """'AxB' -> (kind(A), kind(B)); an argparse error naming `what` otherwise."""
    parts = text.lower().split("x")
    try:
        if len(parts) != 2:
            raise ValueError
        return kind(parts[0]), kind(parts[1])
    except ValueError:
        shown = text if len(text) <= 40 else f"{text[:20]}...({len(text)} characters)"
        raise argparse.ArgumentTypeError(
            f"expected {what} such as {example}, got {shown!r}"
        ) from None


def grid_shape(text: str) -> tuple[int, int]:
    """'RxC' (rows x columns of rooms, positive integers) -> (R, C)."""
    r, c = _pair_of(text, "ROWSxCOLUMNS", "3x3", int)
    if r < 1 or c < 1:
        raise argparse.ArgumentTypeError(f"expected positive rows and columns, got {text!r}")
    return r, c


def world_size(text: str) -> tuple[float, float]:
    """'WxH' (cm, positive finite numbers) -> (W, H)."""
    w, h = _pair_of(text, "WIDTHxHEIGHT in cm", "300x300", float)
    if not (0 < w < float("inf") and 0 < h < float("inf")):
        raise argparse.ArgumentTypeError(f"expected a positive width and height, got {text!r}")
    return w, h


def goal_choice(text: str) -> str | int:
    """'corners', 'all' or a number of goal rooms (an integer >= 2)."""
    if text in ("corners", "all"):
        return text
    return int_from(2, "corners, all or a number of goal rooms >= 2")(text)


#: short flags, each an alias of `--set PATH=VALUE`: (flag, path, type or choices, help)
ALIASES = (
    ("--nav-runs", "nav_runs", positive_int, "scored navigation runs (default: the paper's)"),
    (
        "--kidnap-runs",
        "kidnap_runs",
        nonnegative_int,
        "kidnapping runs a protocol (0: none)",
    ),
    ("--kidnap-protocols", "kidnap_protocols", str, "kidnapping protocols, e.g. paper,random"),
    ("--warmup", "warmup", WARMUP_DRIVERS, "who drives the unscored warm-up segments"),
    ("--recovery-rounds", "recovery_rounds", nonnegative_int, "rounds of supervisor recoveries"),
    ("--recovery-samples", "recovery_samples", positive_int, "samples of the first round"),
    ("--later-recovery-samples", "later_recovery_samples", positive_int, "of each later round"),
    ("--nav-robots", "nav_robots", positive_int, "robots recording the navigation data"),
    ("--loc-units", "hierarchy.loc.n_units", positive_int, "localization reservoir size"),
    ("--loc-samples", "loc_samples", positive_int, "localization training samples"),
    ("--nav-samples", "nav_samples", positive_int, "navigation training samples"),
    ("--nav-members", "nav_members", positive_int, "navigation draws averaged"),
    (
        "--memory-units",
        "memory_units",
        positive_int,
        "memory reservoir size, connections a unit kept",
    ),
    ("--dtype", "dtype", ("float64", "float32"), "every reservoir's weights and states"),
)


def add_config_options(q: argparse.ArgumentParser) -> None:
    """The options `experiment_config` reads: --preset, --config, --set, --quick and the short
    forms of --set (`ALIASES`, --shared-nav-data)."""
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
        action=SetAction,
        metavar="PATH=VALUE",
        help="set any configuration field, dotted (hierarchy.loc.n_units=400); repeatable, "
        "applied in order after --config; see `rcnav config show`; also dtype=float32 (every "
        "reservoir) and memory_units=N (the memory reservoir, its connections a unit kept)",
    )
    q.add_argument("--quick", action="store_true", help="a small smoke-sized run")
    short = q.add_argument_group("short forms of --set")
    for flag, path, kind, text in ALIASES:
        extra = {"choices": kind} if isinstance(kind, tuple) else {"type": kind}
        short.add_argument(
            flag,
            action=SetAction,
            path=path,
            metavar=path.split(".")[-1].upper(),
            help=text,
            **extra,
        )
    short.add_argument(
        "--shared-nav-data",
        action=SetAction,
        path="member_nav_data",
        nargs=0,
        const="false",
        help="member_nav_data=false: every navigation member on the first recording",
    )


def add_eval_options(q: argparse.ArgumentParser) -> None:
    """The options of the commands that run closed-loop drives: --seed, --quiet, --workers."""
    q.add_argument(
        "--seed",
        type=nonnegative_int,
        default=None,
        help="default 0; the root of the run's seed tree: every draw (datasets, reservoirs, "
        "each closed-loop drive) comes from a named child of it",
    )
    q.add_argument("--quiet", action="store_true", help="no progress bars")
    q.add_argument(
        "--workers",
        type=worker_count,
        default=None,
        help="processes for the recordings and closed-loop drives (default: one per core; "
        "the results do not depend on it)",
    )


def add_sweep_options(q: argparse.ArgumentParser) -> None:
    """The options of `rcnav sweep`: the world, seeds, grid, output, baseline and engine, then
    the configuration's (`add_config_options`)."""
    q.add_argument("--world", default="e1", help="built-in name or TOML path (default e1)")
    q.add_argument(
        "--seeds",
        type=seed_spec,
        required=True,
        metavar="K|A-B",
        help="seeds 0 to K-1, or seeds A to B",
    )
    q.add_argument(
        "--grid",
        action="append",
        metavar="PATH=V1,V2,...",
        help="one variant a value (several --grid: every combination), on top of --set; the "
        "variant 'defaults' (no grid value) runs too, unless --baseline is a record file",
    )
    q.add_argument("--out", required=True, help="output folder (a sweep in it resumes)")
    q.add_argument(
        "--runs", type=positive_int, default=None, help="runs a drive (default: the world's)"
    )
    q.add_argument(
        "--baseline",
        default="defaults",
        metavar="VARIANT|RECORD.jsonl",
        help="what the paired comparison is against: a variant's name (default: defaults) "
        "or a record file (benchmarks/records/*.jsonl, another sweep's cells.jsonl)",
    )
    q.add_argument(
        "--engine",
        choices=("auto", "ray", "local"),
        default="auto",
        help='auto (default): Ray where installed (pip install "rcnav[sweep]"), else local '
        "worker processes",
    )
    q.add_argument(
        "--address", default=None, help="a running Ray cluster's address (default: a local one)"
    )
    q.add_argument(
        "--workers",
        type=worker_count,
        default=None,
        help="cells at once on this machine (default: one per core)",
    )
    q.add_argument("--quiet", action="store_true", help="no progress bar")
    add_config_options(q)
