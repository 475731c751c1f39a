"""`can-bridge` command line: odometry on a live bus, replay of a log, hardware in the loop."""

from __future__ import annotations

import argparse
import json
import sys

from can_bridge.mapping import bus_config, load_map

from .dispatch import dispatch


def _add_map_args(p):
    p.add_argument("--map", help="mapping file (TOML) or built-in name (default: diffdrive)")
    p.add_argument("--dbc", help="DBC file (overrides the mapping's)")
    p.add_argument("--out", help="pose CSV to write")


def _print_counters(bridge, file=None):
    print(json.dumps({"pose": [float(v) for v in bridge.pose] if bridge.pose is not None else None,
                      "distance": [float(v) for v in bridge.distance] if bridge.distance is not None else None,
                      "counters": bridge.counters.as_dict()}, indent=1), file=file or sys.stdout)


def odometry_main(argv) -> int:
    p = argparse.ArgumentParser(prog="can-bridge odometry",
                                description="Estimate the pose from encoder frames on a live bus.")
    p.add_argument("--interface", help="python-can interface (default: python-can's config, else socketcan)")
    p.add_argument("--channel", help="bus channel, e.g. can0, vcan0, 239.74.163.2")
    p.add_argument("--bitrate", type=int)
    p.add_argument("--bus-option", action="append", default=[], metavar="KEY=VALUE",
                   help="extra python-can bus argument (repeatable)")
    p.add_argument("--record", help="log every frame received and sent (.blf, .asc, .log, ...)")
    p.add_argument("--duration", type=float, help="stop after this many seconds (default: Ctrl-C)")
    p.add_argument("--every-sample", action="store_true",
                   help="one estimator update per sample, in the receive thread (default: fold samples "
                        "that arrive while the estimator is busy into one update)")
    _add_map_args(p)
    a = p.parse_args(argv)
    try:
        bmap = load_map(a.map, a.dbc)
        cfg = bus_config(a.interface, a.channel, a.bitrate, a.bus_option)
    except ValueError as e:
        p.error(str(e))
    from can_bridge.runner import BridgeRunner
    runner = BridgeRunner(bmap, cfg, record=a.record, csv_path=a.out, coalesce=not a.every_sample,
                          log=lambda text: print(text, file=sys.stderr, flush=True))
    runner.run(a.duration)
    if runner.last_error is not None:
        print(f"last bus error: {runner.last_error}", file=sys.stderr)
    _print_counters(runner.bridge)
    return 0


def replay_main(argv) -> int:
    p = argparse.ArgumentParser(prog="can-bridge replay", description="Run the estimator over a log file.")
    p.add_argument("log", help="log file readable by can.LogReader (.blf, .asc, .log, .trc, ...)")
    p.add_argument("--realtime", action="store_true", help="pace frames at their recorded times")
    _add_map_args(p)
    a = p.parse_args(argv)
    from can_bridge.replay import replay
    try:
        bmap = load_map(a.map, a.dbc)
        bridge = replay(a.log, bmap, realtime=a.realtime, csv_path=a.out)
    except ValueError as e:
        p.error(str(e))
    _print_counters(bridge)
    return 0


def hil_main(argv) -> int:
    from can_bridge.hil import main
    return main(argv)


COMMANDS = {
    "odometry": (odometry_main, "estimate the pose from encoder frames on a live bus"),
    "replay": (replay_main, "run the estimator over a recorded log"),
    "hil": (hil_main, "co-simulate a system with its encoders and motors on a CAN bus"),
}


def main(argv=None) -> int:
    return dispatch("can-bridge", __doc__, COMMANDS, argv)


if __name__ == "__main__":
    sys.exit(main())
