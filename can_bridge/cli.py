"""`can-bridge` command line: odometry on a live bus, replay of a log, hardware in the loop."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import can

from . import mapping


def bus_config(interface=None, channel=None, bitrate=None, extra=()) -> dict:
    """python-can keyword arguments; with no interface given here or in python-can's
    configuration files/environment, ``socketcan``."""
    cfg = {}
    if interface:
        cfg["interface"] = interface
    if channel:
        cfg["channel"] = channel
    if bitrate:
        cfg["bitrate"] = bitrate
    for kv in extra:
        k, sep, v = kv.partition("=")
        if not sep or not k:
            raise ValueError(f"--bus-option must be KEY=VALUE, got {kv!r}")
        try:
            cfg[k] = json.loads(v)
        except json.JSONDecodeError:
            cfg[k] = v
    if "interface" not in cfg:
        try:
            can.util.load_config(config=dict(cfg))
        except can.CanInterfaceNotImplementedError:
            cfg["interface"] = "socketcan"
    return cfg


def load_map(map_arg, dbc=None) -> mapping.BridgeMap:
    """A mapping from a path or a built-in name; ``dbc`` overrides the file's DBC."""
    path = Path(map_arg) if map_arg and (Path(map_arg).exists() or map_arg.endswith(".toml")) \
        else mapping.builtin(map_arg or "diffdrive")
    if dbc is None:
        return mapping.load(path)
    import tomllib
    try:
        raw = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise ValueError(f"mapping file {path} does not exist") from None
    raw["dbc"] = str(Path(dbc).resolve())
    return mapping.from_dict(raw, path)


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
    from .runner import BridgeRunner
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
    from .replay import replay
    try:
        bmap = load_map(a.map, a.dbc)
        bridge = replay(a.log, bmap, realtime=a.realtime, csv_path=a.out)
    except ValueError as e:
        p.error(str(e))
    _print_counters(bridge)
    return 0


def hil_main(argv) -> int:
    from .hil import main
    return main(argv)


COMMANDS = {
    "odometry": (odometry_main, "estimate the pose from encoder frames on a live bus"),
    "replay": (replay_main, "run the estimator over a recorded log"),
    "hil": (hil_main, "co-simulate a system with its encoders and motors on a CAN bus"),
}


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ("-h", "--help") or argv[0] not in COMMANDS:
        p = argparse.ArgumentParser(prog="can-bridge", description=__doc__)
        sub = p.add_subparsers(dest="command", metavar="COMMAND")
        for name, (_, help_) in COMMANDS.items():
            sub.add_parser(name, help=help_)
        if argv and argv[0] not in ("-h", "--help"):
            p.error(f"unknown command {argv[0]!r}; choose from {', '.join(COMMANDS)}")
        p.print_help()
        return 0 if argv else 2
    return int(COMMANDS[argv[0]][0](argv[1:]) or 0)


if __name__ == "__main__":
    sys.exit(main())
