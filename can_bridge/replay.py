"""Offline: run the estimator over a recorded log (BLF, ASC, candump, ... via python-can's readers).

As fast as possible by default; ``realtime=True`` paces frames at their recorded
times through ``can.MessageSync``. Frames with an id of the mapping's [output]
messages (what the bridge itself sends) are skipped. ``is_rx`` is not used to tell
them apart: SocketCAN marks every frame made on the local host (e.g. by another
process on vcan0) as not received. Stale inputs are checked against the log's clock,
before each frame is applied.

Logs are read like a forensic tool reads them: in the text formats (.asc, .log,
.csv, .trc) a line that is not UTF-8 or that the reader cannot parse is skipped and
counted (``bad_log_lines``; the first line numbers in ``LogDamage.lines``) and the
reading goes on; a binary log (.blf, ...) that is truncated or corrupt yields
every frame up to the damage, then ``LogDamage.error`` names the file and the byte
offset. The bridge is always stopped (CSV closed) with what was read.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, field
from pathlib import Path

import can

from .bridge import OdometryBridge
from .mapping import BridgeMap

FIRST_LINES = 10  # bad line numbers kept for the summary


@dataclass
class LogDamage:
    lines: list[int] = field(default_factory=list)   # first bad line numbers (1-based)
    error: str | None = None                         # why reading stopped early, with file and offset

    @property
    def damaged(self) -> bool:
        return bool(self.lines) or self.error is not None


class _Lines:
    """The lines of a text log, each decoded as UTF-8; undecodable lines are skipped and reported."""

    def __init__(self, path, bad):
        self.f = open(path, "rb")
        self.n = 0
        self.bad = bad
        self.pushed = []
        self.closed = False

    def __iter__(self):
        return self

    def __next__(self):
        if self.pushed:
            return self.pushed.pop()
        while True:
            b = self.f.readline()
            if not b:
                raise StopIteration
            self.n += 1
            try:
                return b.decode("utf-8")
            except UnicodeDecodeError:
                self.bad(self.n)

    def close(self):
        self.closed = True
        self.f.close()


_TEXT = {".asc": can.ASCReader, ".log": can.CanutilsLogReader, ".csv": can.CSVReader, ".trc": can.TRCReader}


def read_log(log, damage: LogDamage, on_bad_line=None):
    """Frames of ``log``, skipping what cannot be read (recorded in ``damage``)."""
    log = Path(log)

    def bad(n):
        if len(damage.lines) < FIRST_LINES:
            damage.lines.append(n)
        if on_bad_line is not None:
            on_bad_line(n)

    suffix = log.suffix.lower()
    if suffix in _TEXT:
        lines = _Lines(log, bad)
        try:
            reader = _TEXT[suffix](lines)
            it = iter(reader)
            while True:
                try:
                    msg = next(it)
                except StopIteration:
                    break
                except Exception:  # the reader's parse error of line lines.n (ValueError, IndexError, ...)
                    bad(lines.n)
                    reader = copy.copy(reader)  # same file position and header state, a fresh generator
                    if suffix in (".asc", ".trc"):
                        reader._extract_header = lambda: None
                    elif suffix == ".csv":
                        lines.pushed.append("header\n")  # CSVReader skips its first line
                    it = iter(reader)
                    continue
                yield msg
        finally:
            lines.close()
        return
    try:
        reader = can.LogReader(str(log))
    except Exception as e:  # struct.error, BLFParseError, ... of a damaged header
        damage.error = f"log file {log}: cannot be read as {suffix or 'a log'} ({type(e).__name__}: {e})"
        return
    f = getattr(reader, "file", None)
    try:
        for msg in reader:
            yield msg
    except Exception as e:  # zlib.error, struct.error, BLFParseError of a damaged object
        at = f.tell() if f is not None and not f.closed else "?"
        damage.error = (f"log file {log}: damaged near byte offset {at} ({type(e).__name__}: {e}); "
                        f"frames up to there were used")
    finally:
        reader.stop()
    want = getattr(reader, "file_size", None)  # BLF: the header says how long the file is
    have = log.stat().st_size
    if damage.error is None and isinstance(want, int) and 0 < have < want:
        damage.error = (f"log file {log}: truncated at byte offset {have} of {want} (BLF header); "
                        f"frames up to there were used")


def replay(log, bmap: BridgeMap, *, realtime: bool = False, csv_path=None, keep_poses: bool = False,
           limit: int | None = None, observers=(), on_bridge=None, start=None,
           fast: bool | None = None) -> OdometryBridge:
    """The bridge after every input frame of ``log`` (pose, counters, distance); ``limit`` caps frames.

    The bridge's ``log_damage`` (a ``LogDamage``) says what could not be read. ``observers``
    are called with each input frame after the bridge (e.g. a ``plots.TraceRecorder``);
    ``on_bridge(bridge)`` is called once the bridge exists, before the first frame.
    ``start``: pose (x [m], y [m], phi [rad]) at the first sample (default the mapping's ``[start]``).

    The fast path (``fastreplay``, same results, docs/can_speed.md) runs unless ``fast=False``, the
    mapping needs per-frame work (``fastreplay.supports``), ``realtime`` or observers are given;
    the bridge's ``replay_path`` ("fast" or "per-frame") and ``replay_path_reason`` say which ran and why.
    """
    log = Path(log)
    if not log.exists():
        raise ValueError(f"log file {log} does not exist")
    if not log.is_file():
        raise ValueError(f"log file {log} is not a file")
    why = per_frame_reason(bmap, realtime=realtime, observers=observers, on_bridge=on_bridge, fast=fast)
    if why is None:
        from .fastreplay import replay_file
        bridge = replay_file(log, bmap, csv_path=csv_path, keep_poses=keep_poses, limit=limit, start=start)
        bridge.replay_path, bridge.replay_path_reason = "fast", None
        return bridge
    bridge = _replay_per_frame(log, bmap, realtime=realtime, csv_path=csv_path, keep_poses=keep_poses,
                               limit=limit, observers=observers, on_bridge=on_bridge, start=start)
    bridge.replay_path, bridge.replay_path_reason = "per-frame", why
    return bridge


def per_frame_reason(bmap: BridgeMap, *, realtime=False, observers=(), on_bridge=None, fast=None) -> str | None:
    """Why ``replay`` takes the per-frame path for these arguments (None: the fast path runs)."""
    if fast is False:
        return "fast=False"
    if realtime:
        return "--realtime paces frame by frame"
    if observers or on_bridge is not None:
        return "observers (e.g. --plot) see every frame"
    from .fastreplay import supports
    return supports(bmap)


def _replay_per_frame(log, bmap, *, realtime, csv_path, keep_poses, limit, observers, on_bridge, start):
    own = {(bmap.message(m).frame_id, bmap.message(m).is_extended_frame) for m in bmap.output.values()}
    now = [0.0]
    bridge = OdometryBridge(bmap, csv_path=csv_path, keep_poses=keep_poses, clock=lambda: now[0], start=start)
    damage = bridge.log_damage = LogDamage()
    if on_bridge is not None:
        on_bridge(bridge)

    def counted(_n):
        bridge.counters.bad_log_lines += 1

    n = 0
    try:
        frames = read_log(log, damage, counted)
        if realtime:
            frames = can.MessageSync(frames, gap=0.0)
        for msg in frames:
            if (msg.arbitration_id, msg.is_extended_id) in own:
                continue
            now[0] = msg.timestamp
            bridge.check_stale(msg.timestamp)
            bridge.on_message_received(msg)
            for observe in observers:
                observe(msg)
            n += 1
            if limit is not None and n >= limit:
                break
    finally:
        bridge.stop()
    return bridge
