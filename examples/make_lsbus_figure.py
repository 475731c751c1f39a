"""Draw docs/gallery/lsbus_topologies.png: the three FMI-LS-BUS topologies as co_sim builds them.

    python examples/make_lsbus_figure.py       # -> docs/gallery/lsbus_topologies.png

Left: direct (two nodes, ``connect_bus("enc", "odo")``); middle: bus simulation FMU
(``connect_bus("bus", "enc", "odo", "gw")``); right: the importer's bus, here the python-can bus
reached through ``can_bridge.lsbus_gateway`` (the gateway is the bus for the FMU side).
"""

from __future__ import annotations

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "docs" / "gallery" / "lsbus_topologies.png"


def draw(path: Path = OUT) -> Path:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import FancyBboxPatch

    fig, axes = plt.subplots(1, 3, figsize=(15, 4.6))

    def box(ax, x, y, w, h, text, color):
        ax.add_patch(FancyBboxPatch((x - w / 2, y - h / 2), w, h, boxstyle="round,pad=0.02",
                                    fc=color, ec="black", lw=1.2))
        ax.text(x, y, text, ha="center", va="center", fontsize=8)

    def link(ax, a, b, label_tx, label_rx):
        (x0, y0), (x1, y1) = a, b
        ax.annotate("", xy=(x1, y1 + 0.03), xytext=(x0, y0 + 0.03),
                    arrowprops=dict(arrowstyle="->", color="tab:blue", lw=1.5))
        ax.annotate("", xy=(x0, y0 - 0.03), xytext=(x1, y1 - 0.03),
                    arrowprops=dict(arrowstyle="->", color="tab:red", lw=1.5))
        mx, my = (x0 + x1) / 2, (y0 + y1) / 2
        ax.text(mx, my + 0.1, label_tx, ha="center", fontsize=7, color="tab:blue")
        ax.text(mx, my - 0.14, label_rx, ha="center", fontsize=7, color="tab:red")

    node, bus, ext = "#dbe9f6", "#fde2c4", "#d9f0d3"
    ax = axes[0]
    ax.set_title("1. direct (2 nodes)\nconnect_bus(\"enc\", \"odo\")", fontsize=10)
    box(ax, 0.16, 0.5, 0.3, 0.22, "WheelEncoder\nCan\nenc.Can", node)
    box(ax, 0.84, 0.5, 0.3, 0.22, "DiffDrive\nOdometryCan\nodo.Can", node)
    link(ax, (0.33, 0.5), (0.67, 0.5), "Tx -> Rx", "Rx <- Tx")
    ax.text(0.5, 0.15, "ideal: no timing, no arbitration", ha="center", fontsize=8, style="italic")

    ax = axes[1]
    ax.set_title("2. bus simulation FMU\nconnect_bus(\"bus\", \"enc\", \"odo\", ...)", fontsize=10)
    box(ax, 0.5, 0.5, 0.3, 0.3, "CanBus\n(isBusSimulationFMU)\nNode1..Nodek", bus)
    box(ax, 0.15, 0.85, 0.26, 0.16, "enc", node)
    box(ax, 0.85, 0.85, 0.26, 0.16, "odo", node)
    box(ax, 0.15, 0.15, 0.26, 0.16, "DemoCanNode\n(LS-BUS examples)", node)
    box(ax, 0.85, 0.15, 0.26, 0.16, "gateway", ext)
    for (x, y) in ((0.15, 0.77), (0.85, 0.77), (0.15, 0.23), (0.85, 0.23)):
        ax.annotate("", xy=(0.5 + (x - 0.5) * 0.3, 0.5 + (y - 0.5) * 0.45), xytext=(x, y),
                    arrowprops=dict(arrowstyle="<->", color="tab:purple", lw=1.4))
    ax.text(0.5, 0.02, "arbitration, frame times, Confirm / ArbitrationLost", ha="center", fontsize=8,
            style="italic")

    ax = axes[2]
    ax.set_title("3. importer's bus: python-can via the gateway\ncan-bridge hil SYS.ssp --lsbus bus", fontsize=10)
    box(ax, 0.2, 0.72, 0.34, 0.2, "co_sim system\n(LS-BUS FMUs)", node)
    box(ax, 0.2, 0.3, 0.34, 0.2, "LsBusGateway\nTransmit op <->\ncan.Message", ext)
    box(ax, 0.82, 0.3, 0.32, 0.24, "python-can bus\nvirtual,\nudp_multicast,\nsocketcan", "#eeeeee")
    ax.annotate("", xy=(0.2, 0.41), xytext=(0.2, 0.61), arrowprops=dict(arrowstyle="<->", lw=1.4))
    link(ax, (0.38, 0.3), (0.65, 0.3), "bus.send", "recv")
    ax.text(0.5, 0.05, "Confirm per sent frame; optional real-time pacing", ha="center", fontsize=8,
            style="italic")

    for ax in axes:
        ax.set_xlim(0, 1)
        ax.set_ylim(0, 1)
        ax.axis("off")
    fig.suptitle("FMI-LS-BUS CAN topologies in co_sim (blue: Tx of the left side, red: Tx of the right side)",
                 fontsize=11)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


if __name__ == "__main__":
    print(draw(Path(sys.argv[1]) if len(sys.argv) > 1 else OUT))
