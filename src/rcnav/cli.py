"""Command-line interface: `rcnav world check|show`, `generate`, `dataset show`, `reproduce`, ..."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Sequence

from rcnav.errors import RcnavError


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
