"""Draw the pictures of docs/gallery/ with the code as it is today.

    python examples/make_gallery.py            # -> docs/gallery/*.png

Each picture is what a user's command writes: the demo's figure (``wmr-fmu demo``) and
the signal plots of the shipped reference system (``co-sim run examples/reference_system.ssp
--plot``), so the docs never show a figure the code no longer draws.
"""

from __future__ import annotations

import shutil
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
GALLERY = ROOT / "docs" / "gallery"


def main() -> int:
    from wmr_fmu.apps import cosim, demo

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
    for p in sorted(GALLERY.glob("*.png")):
        print(f"wrote {p.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
