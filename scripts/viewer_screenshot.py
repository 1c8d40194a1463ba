#!/usr/bin/env python
"""A screenshot of ``fusionnet-view``'s recording in the real Rerun viewer: the web viewer
(``rerun --serve-web``) opened in headless Chromium (software rendering), so it works on a machine
without a display or GPU. Writes ``docs/figures/viewer.png`` (or ``--out``).

Needs the viewer extra (``pip install -c constraints.txt -e ".[viewer]"``) and Chromium (Debian:
``apt-get install chromium``). The recording: ``--rrd`` if given, else ``fusionnet-view --save`` of
``--sequence`` (default: scenario 6 of the demo's test rendering, rendered if missing), ``--frames``.

Usage: python scripts/viewer_screenshot.py [--sequence <dir>] [--frames 8] [--rrd <file>]
       [--out docs/figures/viewer.png] [--size 1600x1000] [--wait 40]
"""

from __future__ import annotations

import argparse
import os
import shutil
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait_for(port: int, seconds: float) -> None:
    end = time.time() + seconds
    while time.time() < end:
        with socket.socket() as s:
            if s.connect_ex(("127.0.0.1", port)) == 0:
                return
        time.sleep(0.2)
    raise RuntimeError(f"the Rerun web viewer did not start on port {port} within {seconds:.0f} s")


def default_sequence() -> Path:
    from fusionnet.data.sim.simulate import simulate_sequence
    from fusionnet.data.sweeps import render_history

    demo = ROOT / "outputs" / "sequences" / "512x256_f12_v2" / "seed0" / "scenario6"
    if (demo / "manifest.json").is_file():
        return demo
    root = ROOT / "outputs" / "viewer_sequence" / "scenario6"
    if not (root / "manifest.json").is_file():
        simulate_sequence(6, root, frames=8, width=512, height=256, seed=0)
        render_history(root)
    return root


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sequence", type=Path)
    ap.add_argument("--frames", type=int, default=8)
    ap.add_argument("--rrd", type=Path)
    ap.add_argument("--out", type=Path, default=ROOT / "docs" / "figures" / "viewer.png")
    ap.add_argument("--size", default="1600x1000")
    ap.add_argument("--wait", type=float, default=40.0, help="seconds the page gets to load and draw")
    a = ap.parse_args(argv)
    chromium = shutil.which("chromium") or shutil.which("chromium-browser") or shutil.which("google-chrome")
    rerun = shutil.which("rerun", path=str(BIN)) or shutil.which("rerun")
    if chromium is None or rerun is None:
        print("needs chromium (apt-get install chromium) and rerun (the viewer extra)", file=sys.stderr)
        return 2
    with tempfile.TemporaryDirectory() as tmp:
        rrd = a.rrd
        if rrd is None:
            rrd = Path(tmp) / "frames.rrd"
            seq = a.sequence or default_sequence()
            subprocess.run([str(BIN / "fusionnet-view"), str(seq), "--save", str(rrd), "--frames", str(a.frames)],
                           check=True)  # fmt: skip
        web, grpc = free_port(), free_port()
        server = subprocess.Popen([rerun, "--serve-web", "--web-viewer-port", str(web), "--port", str(grpc), str(rrd)],
                                  stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)  # fmt: skip
        try:
            wait_for(web, 30)
            wait_for(grpc, 30)
            url = f"http://127.0.0.1:{web}/?url=rerun%2Bhttp://127.0.0.1:{grpc}/proxy"
            w, h = a.size.split("x")
            a.out.parent.mkdir(parents=True, exist_ok=True)
            cmd = [chromium, "--headless", "--no-sandbox", "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
                   "--hide-scrollbars", f"--window-size={w},{h}", f"--virtual-time-budget={int(a.wait * 1000)}",
                   f"--screenshot={a.out}", url]  # fmt: skip
            env = {**os.environ, "HOME": tmp}
            subprocess.run(cmd, check=True, env=env, timeout=a.wait + 120, capture_output=True)
        finally:
            server.terminate()
            server.wait(10)
    print(f"wrote {a.out} ({url})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
