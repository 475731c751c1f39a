"""`wmr-fmu` command line: demo, build, list."""

from __future__ import annotations

import argparse
import importlib
import sys

# subcommand -> (module, function, help); each module owns its own arguments
COMMANDS = {
    "demo": ("wmr_fmu.demo", "main", "run the end-to-end demo"),
    "build": ("wmr_fmu.build", "main", "build FMUs into fmus/dist"),
    "list": ("wmr_fmu.build", "list_main", "print the FMU catalog with ports, units and defaults"),
}


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ("-h", "--help") or argv[0] not in COMMANDS:
        p = argparse.ArgumentParser(prog="wmr-fmu", description=__doc__)
        sub = p.add_subparsers(dest="command", metavar="COMMAND")
        for name, (_, _, help_) in COMMANDS.items():
            sub.add_parser(name, help=help_)
        if argv and argv[0] not in ("-h", "--help"):
            p.error(f"unknown command {argv[0]!r}; choose from {', '.join(COMMANDS)}")
        p.print_help()
        return 0 if argv else 2
    mod, fn, _ = COMMANDS[argv[0]]
    return int(getattr(importlib.import_module(mod), fn)(argv[1:]) or 0)


if __name__ == "__main__":
    sys.exit(main())
