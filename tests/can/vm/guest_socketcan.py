"""Runs inside the virtme-ng guest (real kernel SocketCAN on vcan0); writes result.json to argv[1].

Sends WMR_ENC_01 frames of a constant-curvature drive through the kernel's vcan0
with python-can's socketcan interface, plus one corrupted and one repeated frame;
the bridge (BridgeRunner on socketcan) estimates, records a candump log, and the
log is replayed. The host test checks the numbers.
"""

import json
import os
import sys
import time
import traceback
from pathlib import Path

out = Path(sys.argv[1])
IFACE = sys.argv[2] if len(sys.argv) > 2 else "socketcan"  # "virtual" to try the script on a host


def uptime():
    try:
        return float(open("/proc/uptime").read().split()[0])
    except OSError:
        return None


res = {"stage": "import", "uname": os.uname().release, "uptime_start": uptime()}
try:
    import can

    from can_bridge import mapping
    from can_bridge.codec import EncoderFrames
    from can_bridge.replay import replay
    from can_bridge.runner import BridgeRunner

    res["stage"] = "run"
    res["uptime_imported"] = uptime()
    bm = mapping.load(mapping.builtin("diffdrive"))
    enc = EncoderFrames(bm)
    n = 200
    counts = [(1000 + 60 * k, 1000 + 95 * k) for k in range(n)]
    frames = [enc.frames(counts[k], k * 0.01)[0] for k in range(n)]
    bad = bytearray(frames[50].data)
    bad[5] ^= 0x04
    stream = frames[:50] + [can.Message(arbitration_id=0x100, data=bytes(bad), is_extended_id=False)] \
        + frames[50:120] + [frames[119]] + frames[120:]
    log = out / "vcan0.log"
    runner = BridgeRunner(bm, {"interface": IFACE, "channel": "vcan0"}, record=log, coalesce=False)
    tx = can.Bus(interface=IFACE, channel="vcan0")
    with runner:
        res["bus"] = type(runner.bus).__name__
        for f in stream:
            tx.send(f)
            time.sleep(0.001)
        end = time.monotonic() + 60
        while runner.bridge.counters.frames_rx < len(stream) and time.monotonic() < end:
            time.sleep(0.01)
        time.sleep(0.2)
    tx.shutdown()
    b = runner.bridge
    res.update(stage="replay", counters=b.counters.as_dict())
    rep = replay(log, bm)
    res.update(replay_counters=rep.counters.as_dict())
    res.update(stage="done", pose=[float(v) for v in b.pose],
               distance=[float(v) for v in b.distance], counts_first=counts[0], counts_last=counts[-1],
               replay_pose=[float(v) for v in rep.pose], replay_accepted=rep.counters.accepted,
               sent=len(stream))
except BaseException:
    res["error"] = traceback.format_exc()
res["uptime_end"] = uptime()
(out / "result.json").write_text(json.dumps(res))
