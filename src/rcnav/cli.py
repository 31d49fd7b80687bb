"""Command-line interface: `rcnav world check|show`, `generate`, `dataset show`, `reproduce`, ..."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Sequence

from rcnav.errors import FileFormatError, RcnavError


def _world_check(args: argparse.Namespace) -> int:
    from rcnav.world import load_world

    print(load_world(args.world).summary())
    return 0


def _world_show(args: argparse.Namespace) -> int:
    from rcnav.plots import save_figure, world_figure
    from rcnav.world import load_world

    world = load_world(args.world)
    path = save_figure(world_figure(world), args.out)
    print(f"wrote {path}")
    return 0


def _generate(args: argparse.Namespace) -> int:
    from rcnav.datasets import record, save_dataset
    from rcnav.world import load_world

    world = load_world(args.world)
    data = record(world, args.samples, n_robots=args.robots, seed=args.seed,
                  perturb=not args.no_perturb, progress=not args.quiet, desc=f"generate {world.name}")
    path = save_dataset(args.out, data)
    print(f"wrote {path} ({data.n_sequences} sequences x {data.n_steps} steps, "
          f"{data.meta['collisions']} collisions, {data.perturbed.mean():.1%} perturbed steps)")
    return 0


def _dataset_show(args: argparse.Namespace) -> int:
    from rcnav.datasets import load_dataset
    from rcnav.plots import dataset_figure, save_figure
    from rcnav.world import load_world

    data = load_dataset(args.dataset)
    spec = args.world
    if spec is None:
        w = data.meta.get("world")
        if not isinstance(w, dict) or not isinstance(w.get("source"), str):
            raise FileFormatError(
                f"{args.dataset}: field 'world.source' is missing; pass --world"
            )
        spec = w["source"]
    world = load_world(spec)
    data = load_dataset(args.dataset, world)
    path = save_figure(dataset_figure(world, data, args.sequences, args.steps), args.out)
    print(f"wrote {path}")
    return 0


def _positive_int(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}")
    return v


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every subcommand."""
    p = argparse.ArgumentParser(prog="rcnav", description=__doc__)
    sub = p.add_subparsers(dest="command", required=True)

    world = sub.add_parser("world", help="check or draw a world file").add_subparsers(
        dest="world_command", required=True
    )
    c = world.add_parser("check", help="validate a world and print a summary")
    c.add_argument("world", help="built-in name (e1, e2) or path to a TOML file")
    c.set_defaults(func=_world_check)
    s = world.add_parser("show", help="draw walls, rooms, doors and a robot with its sensor rays")
    s.add_argument("world")
    s.add_argument("--out", required=True, help="PNG file to write")
    s.set_defaults(func=_world_show)

    from rcnav.datasets import PAPER_SIZES

    g = sub.add_parser("generate", help="record supervisor drives into a dataset (.npz + .json)")
    g.add_argument("--world", required=True, help="built-in name or TOML path")
    g.add_argument("--samples", type=_positive_int, default=PAPER_SIZES["loc_train"],
                   help="control steps to record in all (default: the paper's 500,000)")
    g.add_argument("--seed", type=int, default=0)
    g.add_argument("--robots", type=_positive_int, default=32, help="robots recorded at once")
    g.add_argument("--no-perturb", action="store_true", help="no noise-injection bursts")
    g.add_argument("--out", required=True, help="output .npz (a .json sidecar is written beside)")
    g.add_argument("--quiet", action="store_true", help="no progress bar")
    g.set_defaults(func=_generate)

    ds = sub.add_parser("dataset", help="inspect datasets").add_subparsers(
        dest="dataset_command", required=True
    )
    d = ds.add_parser("show", help="plot a sample of trajectories on the world, coloured by time")
    d.add_argument("dataset")
    d.add_argument("--out", required=True)
    d.add_argument("--world", default=None, help="world (default: the one the dataset names)")
    d.add_argument("--sequences", type=_positive_int, default=2)
    d.add_argument("--steps", type=_positive_int, default=6000)
    d.set_defaults(func=_dataset_show)

    for register in _EXTRA_COMMANDS:
        register(sub)
    return p


_EXTRA_COMMANDS: list[Callable[[argparse._SubParsersAction], None]] = []


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the exit code (2 on bad input)."""
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except RcnavError as e:
        print(f"rcnav: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("rcnav: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
