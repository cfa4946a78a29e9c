"""Every command and subcommand answers --help."""

from __future__ import annotations

import argparse

import pytest

from botlab.cli import build_parser, main


def _commands(parser, prefix=()):
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                yield prefix + (name,)
                yield from _commands(sub, prefix + (name,))


def test_every_command_has_help(capsys):
    cmds = list(_commands(build_parser()))
    assert ("map", "convert") in cmds and ("log", "info") in cmds
    for cmd in cmds:
        with pytest.raises(SystemExit) as exit_:
            main([*cmd, "--help"])
        assert exit_.value.code == 0, cmd
        assert "usage: botlab" in capsys.readouterr().out


def test_no_command_prints_help_and_fails(capsys):
    assert main([]) == 2
    assert "usage: botlab" in capsys.readouterr().out
