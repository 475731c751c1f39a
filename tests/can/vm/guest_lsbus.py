"""Runs inside the virtme-ng guest (real kernel SocketCAN on vcan0); writes result.json to argv[1].

``can-bridge hil examples/lsbus_reference.ssp --lsbus bus`` on vcan0 (python-can socketcan): the
LS-BUS system's encoder and odometry frames go through the kernel; a listener on vcan0 records
them and sends one frame back, which the gateway must deliver into the system.
"""

import json
import os
import sys
import threading
import time
import traceback
from pathlib import Path

out = Path(sys.argv[1])
IFACE = sys.argv[2] if len(sys.argv) > 2 else "socketcan"  # "virtual" to try the script on a host
CHANNEL = sys.argv[3] if len(sys.argv) > 3 else "vcan0"
REPO = Path(__file__).resolve().parents[3]
res = {"stage": "import", "uname": os.uname().release}
try:
    import can

    bus = can.Bus(interface=IFACE, channel=CHANNEL)
    res["bus"] = type(bus).__name__
    ids, stop = [], threading.Event()

    def listen():
        replied = False
        while not stop.is_set():
            m = bus.recv(timeout=0.1)
            if m is None:
                continue
            ids.append(m.arbitration_id)
            if not replied:
                bus.send(can.Message(arbitration_id=0x7F0, data=b"\x01\x02", is_extended_id=False))
                replied = True

    th = threading.Thread(target=listen, daemon=True)
    th.start()
    res["stage"] = "hil"
    import contextlib
    import io

    from wmr_fmu.apps.canbridge import main
    buf, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(buf), contextlib.redirect_stderr(err):
        try:
            rc = main(["hil", str(REPO / "examples" / "lsbus_reference.ssp"), "--lsbus", "bus", "--interface",
                       IFACE, "--channel", CHANNEL, "--stop", "0.5", "--rt-factor", "1"])
        except SystemExit as e:
            rc = e.code
    time.sleep(0.5)
    stop.set()
    th.join(2.0)
    bus.shutdown()
    res.update(rc=rc, stdout=buf.getvalue(), stderr=err.getvalue()[-3000:], ids=ids)
except Exception:
    res["error"] = f"stage {res['stage']}: {traceback.format_exc()}"
(out / "result.json").write_text(json.dumps(res))
