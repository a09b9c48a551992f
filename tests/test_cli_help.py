"""Every option of every ``m3d2`` and ``bsg`` command says what it does in ``--help``."""

from __future__ import annotations

import argparse
import importlib

import pytest

from bsg.cli import COMMANDS as BSG
from m3d2.cli import COMMANDS as M3D2


@pytest.mark.parametrize(("prog", "name", "module"),
                         [(p, n, m) for p, cmds in (("bsg", BSG), ("m3d2", M3D2)) for n, (m, _) in cmds.items()])
def test_every_option_has_help(prog, name, module):
    parser = argparse.ArgumentParser(prog=f"{prog} {name}")
    importlib.import_module(module).add_arguments(parser)
    silent = [a.option_strings[0] if a.option_strings else a.dest for a in parser._actions
              if not isinstance(a, argparse._HelpAction) and (not a.help or a.help == argparse.SUPPRESS)]
    assert silent == [], f"{prog} {name}: options without help: {silent}"
