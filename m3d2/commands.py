"""Sub-command dispatch shared by the ``m3d2`` and ``bsg`` command lines.

Each sub-command lives in its own module exposing ``add_arguments(parser)`` and ``run(args) -> int``;
only the module of the chosen command is imported, so ``m3d2 eval`` never pays for torch.
Malformed inputs (:class:`~m3d2.errors.FormatError`) and bad arguments (:class:`~m3d2.errors.InputError`)
become a one-line message on stderr and exit code 2.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from m3d2.errors import FormatError, InputError


def dispatch(prog: str, description: str, commands: dict[str, tuple[str, str]], argv=None) -> int:
    """Run ``prog <command> [args]``; ``commands`` maps a name to (module path, one-line help)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ("-h", "--help"):
        width = max(len(c) for c in commands)
        lines = [f"usage: {prog} <command> [options]", "", description, "", "commands:"]
        lines += [f"  {name.ljust(width)}  {help_}" for name, (_, help_) in commands.items()]
        lines += ["", f"Run '{prog} <command> --help' for the options of a command."]
        print("\n".join(lines))
        return 0 if argv else 2
    if argv[0] in ("-V", "--version"):
        from m3d2 import __version__

        print(f"{prog} {__version__}")
        return 0
    name, rest = argv[0], argv[1:]
    if name not in commands:
        print(f"{prog}: error: unknown command '{name}' (choose from {', '.join(commands)})", file=sys.stderr)
        return 2
    module = importlib.import_module(commands[name][0])
    parser = argparse.ArgumentParser(prog=f"{prog} {name}", description=commands[name][1])
    module.add_arguments(parser)
    args = parser.parse_args(rest)
    try:
        return int(module.run(args) or 0)
    except (FormatError, InputError) as e:
        print(f"{prog} {name}: error: {e}", file=sys.stderr)
        return 2
