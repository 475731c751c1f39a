"""Offline: run the estimator over a recorded log (BLF, ASC, candump, ... via ``can.LogReader``).

As fast as possible by default; ``realtime=True`` paces frames at their recorded
times through ``can.MessageSync``. Frames with an id of the mapping's [output]
messages (what the bridge itself sends) are skipped. ``is_rx`` is not used to tell
them apart: SocketCAN marks every frame made on the local host (e.g. by another
process on vcan0) as not received. Stale inputs are checked against the log's clock.
"""

from __future__ import annotations

from pathlib import Path

import can

from .bridge import OdometryBridge
from .mapping import BridgeMap


def replay(log, bmap: BridgeMap, *, realtime: bool = False, csv_path=None, keep_poses: bool = False,
           limit: int | None = None) -> OdometryBridge:
    """The bridge after every input frame of ``log`` (pose, counters, distance); ``limit`` caps frames."""
    log = Path(log)
    if not log.exists():
        raise ValueError(f"log file {log} does not exist")
    own = {(bmap.message(m).frame_id, bmap.message(m).is_extended_frame) for m in bmap.output.values()}
    now = [0.0]
    bridge = OdometryBridge(bmap, csv_path=csv_path, keep_poses=keep_poses, clock=lambda: now[0])
    n = 0
    try:
        with can.LogReader(str(log)) as reader:
            frames = can.MessageSync(reader, gap=0.0) if realtime else reader
            for msg in frames:
                if (msg.arbitration_id, msg.is_extended_id) in own:
                    continue
                now[0] = msg.timestamp
                bridge.on_message_received(msg)
                bridge.check_stale(msg.timestamp)
                n += 1
                if limit is not None and n >= limit:
                    break
    finally:
        bridge.stop()
    return bridge
