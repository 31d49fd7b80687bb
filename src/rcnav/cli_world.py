"""`rcnav world check|show|generate`: the world commands, their handlers and options."""

from __future__ import annotations

import argparse
from pathlib import Path

from rcnav.cli_args import goal_choice, grid_shape, nonnegative_int, world_size
from rcnav.errors import ConfigError


def world_check(args: argparse.Namespace) -> int:
    from rcnav.env.world import load_world

    print(load_world(args.world).summary())
    return 0


def world_show(args: argparse.Namespace) -> int:
    from rcnav.env.world import load_world
    from rcnav.experiment.plots import save_figure, world_figure

    world = load_world(args.world)
    path = save_figure(world_figure(world), args.out)
    print(f"wrote {path}")
    return 0


def world_generate(args: argparse.Namespace) -> int:
    from rcnav.env.generate import GenerateParams, generate_file
    from rcnav.fileio import atomic_write_bytes

    out = Path(args.out)
    if out.is_dir() or (out.parent.exists() and not out.parent.is_dir()):
        raise ConfigError(f"--out {args.out}: a folder, or in something that is not a folder")
    if out.suffix != ".toml":
        raise ConfigError(f"--out {args.out}: expected a world file name ending in .toml")
    params = GenerateParams(*args.rooms, size=args.size, goals=args.goals, pillars=args.pillars)
    gen, text = generate_file(params, args.seed)
    atomic_write_bytes(out, text.encode())
    (w, h), goals = gen.size, ", ".join(map(str, gen.goals))
    print(
        f"wrote {out}: world {gen.name!r}, {w:g} x {h:g} cm, {len(gen.doors)} doors, goal rooms "
        f"{goals}, {len(gen.pillars)} pillars"
    )
    return 0


def add_world_commands(sub, figure_out_help: str) -> None:
    """The `world` command and its subcommands, on the top-level subparsers `sub`."""
    world = sub.add_parser("world", help="check, draw or generate a world file").add_subparsers(
        dest="world_command", required=True
    )
    c = world.add_parser("check", help="validate a world and print a summary")
    c.add_argument("world", help="built-in name (e1, e2, e2-symmetric) or path to a TOML file")
    c.set_defaults(func=world_check)
    s = world.add_parser("show", help="draw walls, rooms, doors and a robot with its sensor rays")
    s.add_argument("world", help="built-in name (e1, e2, e2-symmetric) or path to a TOML file")
    s.add_argument("--out", required=True, help=figure_out_help)
    s.set_defaults(func=world_show)
    wg = world.add_parser(
        "generate",
        help="draw a grid world of rooms of varied sizes and doorways into a TOML file",
        description="Draw an R x C grid of rooms: column widths and row heights, doorways at "
        "drawn places along the shared walls (a random spanning tree of the grid and some "
        "more doors, redrawn until no two rooms are alike), goal rooms and optional pillars; "
        "the same seed writes the same file.",
    )
    wg.add_argument("--seed", type=nonnegative_int, required=True, help="the world's seed")
    wg.add_argument(
        "--rooms", type=grid_shape, required=True, metavar="RxC", help="rows x columns of rooms"
    )
    wg.add_argument(
        "--size",
        type=world_size,
        default=None,
        metavar="WxH",
        help="total width x height in cm (default: each room side drawn)",
    )
    wg.add_argument(
        "--goals",
        type=goal_choice,
        default="corners",
        metavar="corners|all|N",
        help="goal rooms: the corner rooms (default), every room, or N rooms drawn by the seed",
    )
    wg.add_argument(
        "--pillars",
        type=nonnegative_int,
        default=0,
        metavar="K",
        help="K disc pillars in the rooms, as [[obstacles]] (default 0)",
    )
    wg.add_argument("--out", required=True, metavar="F.toml", help="the world file to write")
    wg.set_defaults(func=world_generate)
