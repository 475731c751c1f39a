"""Real SocketCAN: the socketcan interface end to end on vcan0 inside a virtme-ng VM.

The guest boots Debian's kernel (linux-image-amd64, installed by .ci/run) on the
host's own filesystem with ``vng --disable-kvm``, loads vcan, brings up vcan0 and
runs tests/can/vm/guest_socketcan.py, which writes its result into a folder shared
with --rwdir. The VM gets a hard timeout; a failure shows the guest's log.
"""

import glob
import json
import math
import os
import shutil
import signal
import subprocess
import sys
import sysconfig
import tempfile
import textwrap
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent
REPO = HERE.parents[1]
# s: boot (half a minute to two without KVM, by host load) + python in the guest; a slow
# machine may raise it with WMR_VM_TIMEOUT
TIMEOUT = float(os.environ.get("WMR_VM_TIMEOUT", 240))
R, L, CPR = 0.05, 0.3, 4096


def kernel():
    ks = sorted(glob.glob("/boot/vmlinuz-*"))
    return ks[-1] if ks else None


@pytest.mark.vm
def test_socketcan_end_to_end_on_vcan0_in_a_vm():
    vng = shutil.which("vng")
    k = kernel()
    missing = [w for w, ok in (("vng (pip: virtme-ng)", vng), ("a kernel in /boot (apt: linux-image-amd64)", k),
                               ("qemu-system-x86_64 (apt: qemu-system-x86)", shutil.which("qemu-system-x86_64")))
               if not ok]
    assert not missing, f"the SocketCAN VM test needs {', '.join(missing)}; bash .ci/run installs them"
    # not under pytest's basetemp: another pytest run may prune that while the VM runs
    out = Path(tempfile.mkdtemp(prefix="wmr-can-vm-"))
    try:
        _run_vm(vng, k, out)
    finally:
        shutil.rmtree(out, ignore_errors=True)


def _run_vm(vng, k, out):
    (out / "guest.sh").write_text(textwrap.dedent(f"""\
        exec > {out}/guest.log 2>&1
        echo "guest up: $(cut -d' ' -f1 /proc/uptime) s after boot"
        set -x
        modprobe vcan && ip link add dev vcan0 type vcan && ip link set up vcan0
        ip -details link show vcan0
        cd {REPO} && PYTHONPATH={REPO}:{sysconfig.get_paths()["purelib"]}:{sysconfig.get_paths()["platlib"]} \
            {sys.executable} -S -B {HERE}/vm/guest_socketcan.py {out}
        echo guest-exit $? after $(cut -d' ' -f1 /proc/uptime) s
        """))
    # the root is exported read-only over 9p: let the guest cache it (cache=loose), python -S
    # skips site's .pth scan; both cut the guest's file round trips, slow under emulation
    cmd = [vng, "--run", k, "--disable-kvm", "--memory", "1G", "--cpus", "2", "--rwdir", str(out),
           "--append", "rootflags=version=9p2000.L,trans=virtio,access=any,msize=524288,cache=loose",
           "--exec", f"sh {out}/guest.sh"]
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                         start_new_session=True, cwd=out)
    try:
        host_log, _ = p.communicate(timeout=TIMEOUT)
    except subprocess.TimeoutExpired:
        os.killpg(p.pid, signal.SIGKILL)
        host_log, _ = p.communicate()
        pytest.fail(f"VM did not finish within {TIMEOUT} s\n--- vng ---\n{host_log[-4000:]}\n"
                    f"--- guest ---\n{_read(out / 'guest.log')}")
    res_file = out / "result.json"
    assert res_file.exists(), (f"guest wrote no result (vng exit {p.returncode})\n--- vng ---\n{host_log[-4000:]}\n"
                               f"--- guest ---\n{_read(out / 'guest.log')}")
    res = json.loads(res_file.read_text())
    assert "error" not in res, res["error"] + "\n--- guest ---\n" + _read(out / "guest.log")
    assert res["uname"] == Path(k).name.removeprefix("vmlinuz-")  # it ran on the VM's kernel
    assert res["bus"] == "SocketcanBus"
    c = res["counters"]
    assert res["sent"] == 202 and c["frames_rx"] == 202
    assert (c["accepted"], c["bad_checksum"], c["duplicate"], c["late"]) == (200, 1, 1, 0)
    # constant curvature: the exact arc of the travelled counts (closed form)
    s = [R * 2 * math.pi * (b - a) / CPR for a, b in zip(res["counts_first"], res["counts_last"])]
    phi = (s[1] - s[0]) / L
    Rc = L / 2 * (s[1] + s[0]) / (s[1] - s[0])
    assert res["pose"] == pytest.approx([Rc * math.sin(phi), Rc * (1 - math.cos(phi)), phi], abs=1e-9)
    assert res["distance"] == pytest.approx(s, rel=1e-15)
    # the candump log recorded in the VM replays to the same estimate
    assert res["replay_accepted"] == 200 and res["replay_pose"] == pytest.approx(res["pose"], abs=1e-12)
    assert (out / "vcan0.log").read_text().count("vcan0") >= 202
    assert res["uptime_end"] > res["uptime_imported"] > res["uptime_start"] > 0


def _read(p):
    try:
        return Path(p).read_text()[-6000:]
    except OSError:
        return "(no guest log)"
