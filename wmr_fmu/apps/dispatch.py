"""One way of dispatching subcommands for every command line of the project.

``commands`` maps a subcommand to ``(handler, help)``; a handler takes the remaining
arguments and owns their parsing (argparse's own ``-h`` and usage errors, exit 2).
"""

from __future__ import annotations

import argparse
import importlib
import sys


def _resolve(handler):
    if isinstance(handler, str):  # "module:function", imported only when chosen
        mod, _, fn = handler.partition(":")
        return getattr(importlib.import_module(mod), fn)
    return handler


def dispatch(prog: str, description: str, commands: dict, argv=None) -> int:
    """Run ``commands[argv[0]]`` on ``argv[1:]``; print the command list for none or ``-h``
    (exit 0 for ``-h``, 2 for none), and exit 2 naming the choices for an unknown one."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ("-h", "--help") or argv[0] not in commands:
        p = argparse.ArgumentParser(prog=prog, description=description)
        sub = p.add_subparsers(dest="command", metavar="COMMAND")
        for name, (_, help_) in commands.items():
            sub.add_parser(name, help=help_)
        if argv and argv[0] not in ("-h", "--help"):
            p.error(f"unknown command {argv[0]!r}; choose from {', '.join(commands)}")
        p.print_help()
        return 0 if argv else 2
    return int(_resolve(commands[argv[0]][0])(argv[1:]) or 0)
