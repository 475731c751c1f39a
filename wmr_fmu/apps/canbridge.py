"""`can-bridge` command line: odometry on a live bus, replay of a log, hardware in the loop.

Exit status: 0 ok; 1 the bus never opened (live) or the co-simulation failed (hil);
2 bad input (arguments, mapping, files, parameters a component refuses), one line on stderr; 3 the distance is
uncertain (an outage longer than the counters can span: ``distance_uncertain``);
4 the log is damaged (lines skipped or reading stopped early), the result covers
what could be read. 3 wins over 4. The summary (JSON on stdout) is printed for 0, 1, 3, 4.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

from can_bridge.mapping import bus_config, load_map

from .dispatch import dispatch

EXIT_OK, EXIT_BUS, EXIT_USAGE, EXIT_UNCERTAIN, EXIT_LOG_DAMAGED = 0, 1, 2, 3, 4


def _add_plot_arg(p):
    p.add_argument("--plot", nargs="?", const="", metavar="PNG",
                   help="write the figure (path, wheel speeds, fault counters; 1200x800 px) to PNG "
                        "(default: next to --out, else <log or odometry>.png here)")


def _write_plot(recorder, where: str, fallback: str, title: str) -> None:
    from can_bridge import plots
    path = Path(where) if where else Path(fallback)
    print(f"wrote {plots.draw(recorder.trace(), path, title=title)}", file=sys.stderr)


def _add_map_args(p):
    p.add_argument("--map", help="mapping file (TOML) or built-in name (default: diffdrive)")
    p.add_argument("--dbc", help="DBC file (overrides the mapping's)")
    p.add_argument("--out", help="pose CSV to write")
    _add_start_arg(p)


def _add_start_arg(p):
    p.add_argument("--start", metavar="X,Y,PHI",
                   help="pose at the first sample: x [m], y [m], phi [rad] (overrides the mapping's [start])")


def _start(p, text):
    """``--start X,Y,PHI`` as three finite floats (None if not given); a bad value exits 2."""
    import math
    if text is None:
        return None
    parts = text.split(",")
    try:
        q = tuple(float(v) for v in parts)
    except ValueError:
        q = ()
    if len(q) != 3 or not all(math.isfinite(v) for v in q):
        p.error(f"--start must be X,Y,PHI: three finite numbers x [m], y [m], phi [rad], got {text!r}")
    return q


def _floats(a):
    import numpy as np
    return None if a is None else np.asarray(a, dtype=float).tolist()


def summary(bridge, **extra) -> dict:
    """Pose [m, m, rad], its covariance P (x, y, phi[, gyro bias]), wheel distances [m], the gyro
    bias [rad/s] with a [gyro], flags and counters."""
    est = bridge.estimator
    gyro = {"gyro_bias": float(est.bias)} if getattr(est, "bias", None) is not None else {}
    return {"pose": _floats(bridge.pose), "P": _floats(getattr(est, "P", None)), **gyro,
            "distance": _floats(bridge.distance), "distance_uncertain": bridge.distance_uncertain,
            **extra, "counters": bridge.counters.as_dict()}


def _print_counters(bridge, file=None, **extra):
    print(json.dumps(summary(bridge, **extra), indent=1), file=file or sys.stdout)


def _status(bridge, damaged=False) -> int:
    if bridge.distance_uncertain:
        print(f"can-bridge: distance uncertain: {bridge.counters.wrap_ambiguous} gap(s) longer than the "
              f"wheel counters can span at max_wheel_speed (see wrap_ambiguous, P)", file=sys.stderr)
        return EXIT_UNCERTAIN
    return EXIT_LOG_DAMAGED if damaged else EXIT_OK


def _interface_ok(p, cfg):
    from can.interfaces import VALID_INTERFACES
    name = cfg.get("interface")
    if name is not None and name not in VALID_INTERFACES:
        import difflib
        close = difflib.get_close_matches(str(name), sorted(VALID_INTERFACES), n=1)
        p.error(f"--interface {name!r} is not a python-can interface"
                f"{f' (did you mean {close[0]!r}?)' if close else ''}")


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
    _add_plot_arg(p)
    a = p.parse_args(argv)
    if a.duration is not None and not a.duration > 0:
        p.error(f"--duration must be > 0 s, got {a.duration!r}")
    start = _start(p, a.start)
    try:
        bmap = load_map(a.map, a.dbc)
        cfg = bus_config(a.interface, a.channel, a.bitrate, a.bus_option)
    except ValueError as e:
        p.error(str(e))
    _interface_ok(p, cfg)
    from can_bridge.runner import RT_ENV, BridgeRunner, check_rt_priority
    try:
        check_rt_priority(os.environ.get(RT_ENV) or 0, RT_ENV)
    except ValueError as e:
        p.error(str(e))
    try:
        runner = BridgeRunner(bmap, cfg, record=a.record, csv_path=a.out, coalesce=not a.every_sample,
                              log=lambda text: print(text, file=sys.stderr, flush=True), start=start)
    except (OSError, ValueError) as e:
        p.error(f"cannot write {a.record if a.record else a.out}: {e}")
    rec = None
    if a.plot is not None:
        from can_bridge.plots import TraceRecorder
        rec = TraceRecorder(runner.bridge)
        runner.observers.append(rec)
    runner.run(a.duration)
    if rec is not None:
        _write_plot(rec, a.plot, str(Path(a.out).with_suffix(".png")) if a.out else "odometry.png",
                    f"odometry on {cfg.get('interface', '?')}:{cfg.get('channel', '?')}")
    if runner.last_error is not None:
        print(f"last bus error: {runner.last_error}", file=sys.stderr)
    _print_counters(runner.bridge)
    if runner.opens == 0:
        print(f"can-bridge: the bus {cfg.get('interface', '?')}:{cfg.get('channel', '?')} never opened "
              f"({runner.last_error})", file=sys.stderr)
        return EXIT_BUS
    return _status(runner.bridge)


def replay_main(argv) -> int:
    p = argparse.ArgumentParser(prog="can-bridge replay", description="Run the estimator over a log file.")
    p.add_argument("log", help="log file readable by can.LogReader (.blf, .asc, .log, .trc, ...)")
    p.add_argument("--realtime", action="store_true", help="pace frames at their recorded times")
    _add_map_args(p)
    _add_plot_arg(p)
    a = p.parse_args(argv)
    start = _start(p, a.start)
    import can.io.player

    from can_bridge.replay import replay
    suffix = a.log.lower().rsplit(".", 1)[-1] if "." in a.log else ""
    if f".{suffix}" not in can.io.player.MESSAGE_READERS:
        p.error(f"log file {a.log}: unknown format .{suffix} (readable: "
                f"{', '.join(sorted(can.io.player.MESSAGE_READERS))})")
    from can_bridge.plots import TraceRecorder
    recorder = []  # the TraceRecorder of the replay's bridge, with --plot

    def observe(msg):
        recorder[0](msg)
    try:
        bmap = load_map(a.map, a.dbc)
        bridge = replay(a.log, bmap, realtime=a.realtime, csv_path=a.out, start=start,
                        observers=[observe] if a.plot is not None else (),
                        on_bridge=(lambda b: recorder.append(TraceRecorder(b))) if a.plot is not None else None)
    except ValueError as e:
        p.error(str(e))
    except OSError as e:
        p.error(f"{e.filename or a.log}: {e.strerror or e}")
    d = bridge.log_damage
    if recorder:
        _write_plot(recorder[0], a.plot, str(Path(a.out).with_suffix(".png")) if a.out else Path(a.log).stem + ".png",
                    f"replay of {Path(a.log).name}")
    _print_counters(bridge, bad_log_lines_at=d.lines, log_error=d.error, replay_path=bridge.replay_path,
                    replay_path_reason=bridge.replay_path_reason, replay_frames=getattr(bridge, "replay_frames", None))
    if d.lines:
        print(f"can-bridge: {a.log}: {bridge.counters.bad_log_lines} unreadable line(s) skipped, first at "
              f"line {', '.join(map(str, d.lines))}", file=sys.stderr)
    if d.error:
        print(f"can-bridge: {d.error}", file=sys.stderr)
    return _status(bridge, d.damaged)


def hil_main(argv) -> int:
    """`can-bridge hil SYSTEM.ssp --channel vcan0 --encoder enc_L.count ... --command pi_L.omega_ref ...`"""
    from can_bridge import hil
    p = argparse.ArgumentParser(prog="can-bridge hil", description=hil.__doc__.split("\n\n")[0])
    p.add_argument("ssp", help="system (SSP archive) to co-simulate")
    p.add_argument("--interface", help="python-can interface (default: python-can's config, else socketcan)")
    p.add_argument("--channel", help="bus channel, e.g. vcan0")
    p.add_argument("--map", help="mapping file or built-in name (default: diffdrive)")
    p.add_argument("--encoder", action="append", default=[], metavar="INST.VAR",
                   help="encoder output feeding wheel i of the mapping, in wheel order (repeatable)")
    p.add_argument("--command", action="append", default=[], metavar="INST.VAR",
                   help="input set from wheel i's motor set-point, in wheel order (repeatable)")
    p.add_argument("--stop", type=float, help="stop time [s] (default: the SSP's)")
    p.add_argument("--step", type=float, help="base step [s] (default: the SSP's)")
    p.add_argument("--rt-factor", type=float, default=1.0)
    p.add_argument("--out", help="result CSV")
    p.add_argument("--lsbus", metavar="INST[.TERMINAL]",
                   help="the SSP is a system of FMI-LS-BUS FMUs: join this CAN terminal (a node's, or a free "
                        "terminal of its bus simulation FMU) to the bus through can_bridge.lsbus_gateway "
                        "instead of the encoder/motor mapping")
    a = p.parse_args(argv)
    import can

    from co_sim.component import StepFailed
    try:
        bmap = load_map(a.map)
        cfg = bus_config(a.interface, a.channel)
    except ValueError as e:
        p.error(str(e))
    _interface_ok(p, cfg)
    if a.lsbus:
        return _hil_lsbus(p, a, cfg)
    try:
        rep, res = hil.run(a.ssp, bmap, cfg, a.encoder, a.command, stop=a.stop, step=a.step,
                           rt_factor=a.rt_factor, out=a.out)
    except (ValueError, FileNotFoundError, KeyError) as e:
        p.error(str(e).strip("'\""))
    except (can.CanError, OSError) as e:
        p.error(f"bus {cfg.get('interface', '?')}:{cfg.get('channel', '?')}: {e}")
    except StepFailed as e:  # one line: the failure and the component's error log lines
        lines = str(e).splitlines()
        errors = [ln.strip() for ln in lines[1:] if "ERROR" in ln]
        text = "; ".join(lines[:1] + errors)
        if "Initialization" in lines[0] or "in initialisation mode" in lines[0]:  # refused parameters: bad input
            p.error(text)
        print(f"can-bridge hil: {text}", file=sys.stderr)
        return EXIT_BUS
    print(f"hil: {rep['frames_sent']} encoder frames, {rep['command_frames']} command frames, "
          f"{rep['deadline_misses']} deadline misses; lateness p50 {rep['lateness']['p50'] * 1e3:.3f} ms "
          f"p99 {rep['lateness']['p99'] * 1e3:.3f} ms; command latency p50 "
          f"{rep['command_latency']['p50'] * 1e3:.3f} ms p99 {rep['command_latency']['p99'] * 1e3:.3f} ms")
    if getattr(res, "realtime", None):
        print(f"master: {res.realtime}")
    return EXIT_OK


def _hil_lsbus(p, a, cfg) -> int:
    """`can-bridge hil SYSTEM.ssp --lsbus INST[.TERMINAL] --channel vcan0`: an LS-BUS system on a bus."""
    import can

    from can_bridge import lsbus_gateway
    from co_sim.component import StepFailed
    if a.encoder or a.command:
        p.error("--lsbus runs the FMUs' own CAN terminals: --encoder/--command do not apply")
    try:
        rep, res = lsbus_gateway.run(a.ssp, cfg, a.lsbus, stop=a.stop, step=a.step, rt_factor=a.rt_factor,
                                     out=a.out)
    except (ValueError, FileNotFoundError, KeyError) as e:
        p.error(str(e).strip("'\""))
    except (can.CanError, OSError) as e:
        p.error(f"bus {cfg.get('interface', '?')}:{cfg.get('channel', '?')}: {e}")
    except StepFailed as e:
        lines = str(e).splitlines()
        print(f"can-bridge hil: {'; '.join(lines[:1] + [ln.strip() for ln in lines[1:] if 'ERROR' in ln])}",
              file=sys.stderr)
        return EXIT_BUS
    print(f"hil --lsbus {a.lsbus}: {rep['frames_sent']} frames sent, {rep['frames_received']} received, "
          f"{rep['ignored_operations']} other operations, {rep['own_echoes']} own echoes dropped, "
          f"{rep['deadline_misses']} deadline misses; "
          f"lateness p50 {rep['lateness']['p50'] * 1e3:.3f} ms p99 {rep['lateness']['p99'] * 1e3:.3f} ms")
    return EXIT_OK


COMMANDS = {
    "odometry": (odometry_main, "estimate the pose from encoder frames on a live bus"),
    "replay": (replay_main, "run the estimator over a recorded log"),
    "hil": (hil_main, "co-simulate a system with its encoders and motors on a CAN bus"),
}


def main(argv=None) -> int:
    return dispatch("can-bridge", __doc__, COMMANDS, argv)


if __name__ == "__main__":
    sys.exit(main())
