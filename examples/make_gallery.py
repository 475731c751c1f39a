"""Draw the pictures of docs/gallery/ with the code as it is today.

    python examples/make_gallery.py            # -> docs/gallery/*.png

Each picture is what a user's command writes: the demo's figure (``wmr-fmu demo``), the
signal plots of the shipped reference system (``co-sim run examples/reference_system.ssp
--plot``), a sweep's figure (``co-sim sweep ... --plot``) and a replay's (``can-bridge replay
--plot`` of a log with a corrupted frame and a short outage), so the docs never show a figure
the code no longer draws.
"""

from __future__ import annotations

import shutil
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
GALLERY = ROOT / "docs" / "gallery"


def replay_log(path: Path) -> Path:
    """A candump log of the project's encoder frames: 20 s on an arc, one frame with a broken
    CRC at 5 s, no frames from 12 to 12.5 s."""
    import can

    from can_bridge import mapping
    from can_bridge.codec import EncoderFrames
    enc = EncoderFrames(mapping.load(mapping.builtin("diffdrive")))
    with can.Logger(str(path)) as w:
        for k in range(2000):
            if 1200 <= k < 1250:
                continue
            f = enc.frames((70 * k, 90 * k), 0.01 * k, timestamp=0.01 * k)[0]
            if k == 500:
                f.data[0] ^= 0x5A
            w.on_message_received(f)
    return path


def main() -> int:
    from wmr_fmu.apps import canbridge, cosim, demo

    GALLERY.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="wmr_gallery_") as d:
        d = Path(d)
        if demo.main(["--out", str(d / "demo"), "--no-can"]) != 0:
            return 1
        shutil.copyfile(d / "demo" / "demo.png", GALLERY / "demo_trajectory.png")
        if cosim.main(["run", str(ROOT / "examples" / "reference_system.ssp"), "--stop", "10",
                       "--out", str(d / "ref" / "reference.csv"), "--plot"]) != 0:
            return 1
        for png in sorted((d / "ref").glob("*.png")):
            shutil.copyfile(png, GALLERY / png.name)
        from co_sim.batch import sweep
        sweep(ROOT / "examples" / "reference_system.ssp", grid={"robot.m": [4.0, 8.0, 12.0],
                                                                    "robot.b": [0.25, 0.3, 0.35]},
              metrics=["err=pose_error(odo_exact.x,odo_exact.y,robot.x,robot.y)"], stop=5.0,
              out=d / "sweep", executor="serial", progress=False, plots=True)
        shutil.copyfile(d / "sweep" / "plots" / "err.png", GALLERY / "sweep_err.png")
        log = replay_log(d / "run.log")
        if canbridge.main(["replay", str(log), "--plot", str(GALLERY / "replay.png")]) not in (0, 3):
            return 1
    for p in sorted(GALLERY.glob("*.png")):
        print(f"wrote {p.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
