"""`wmr-fmu` command line: demo, build, list."""

from __future__ import annotations

import sys

from .dispatch import dispatch

# subcommand -> (handler, help); each handler owns its own arguments
COMMANDS = {
    "demo": ("wmr_fmu.apps.demo:main", "run the end-to-end demo"),
    "build": ("wmr_fmu.apps.build:main", "build FMUs into fmus/dist"),
    "list": ("wmr_fmu.apps.build:list_main", "print the FMU catalog with ports, units and defaults"),
    "calibrate": ("wmr_fmu.apps.calibrate:main", "fit the odometry geometry to ground truth from a CAN or CSV log"),
}


def main(argv=None) -> int:
    return dispatch("wmr-fmu", __doc__, COMMANDS, argv)


if __name__ == "__main__":
    sys.exit(main())
