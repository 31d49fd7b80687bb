"""Every command and argument of the CLI says what it is for in `--help`."""

from __future__ import annotations

import argparse

import pytest

from rcnav.cli import build_parser, main


def _commands(
    parser: argparse.ArgumentParser, path: tuple[str, ...] = ()
) -> list[tuple[tuple[str, ...], argparse.ArgumentParser]]:
    """(command words, parser) of the parser and every subcommand below it."""
    out = [(path, parser)]
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            helped = {a.dest for a in action._choices_actions if a.help}
            for name, sub in action.choices.items():
                assert name in helped, f"rcnav {' '.join(path)} {name}: no help"
                out += _commands(sub, (*path, name))
    return out


COMMANDS = _commands(build_parser())


def test_every_subcommand_is_found():
    leaves = {" ".join(p) for p, _ in COMMANDS}
    assert {"world check", "generate", "reproduce", "evaluate", "drive"} <= leaves


@pytest.mark.parametrize("path,parser", COMMANDS, ids=[" ".join(p) or "rcnav" for p, _ in COMMANDS])
def test_every_argument_has_help(path, parser):
    missing = [
        "/".join(a.option_strings) or a.dest
        for a in parser._actions
        if not isinstance(a, argparse._HelpAction | argparse._SubParsersAction) and not a.help
    ]
    assert not missing, f"rcnav {' '.join(path)}: arguments without help: {missing}"


def test_help_of_a_subcommand_prints_and_exits_zero(capsys):
    with pytest.raises(SystemExit) as e:
        main(["drive", "--help"])
    assert e.value.code == 0
    assert "one of the world's goal rooms" in capsys.readouterr().out
