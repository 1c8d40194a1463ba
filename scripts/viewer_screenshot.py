#!/usr/bin/env python
"""A screenshot of ``fusionnet-view``'s recording in the real Rerun viewer: the web viewer
(``rerun --serve-web``) opened in headless Chromium (software rendering), so it works on a machine
without a display or GPU. Writes ``docs/figures/viewer.png`` (or ``--out``). The page gets
``--wait`` seconds of real time to load the viewer and the recording (Chromium's own
``--screenshot`` fires before the viewer's WebAssembly has started), then the picture is taken
through Chromium's DevTools protocol (a minimal WebSocket client of the standard library).

Needs the viewer extra (``pip install -c constraints.txt -e ".[viewer]"``) and Chromium (Debian:
``apt-get install chromium``). The recording: ``--rrd`` if given, else ``fusionnet-view --save`` of
``--sequence`` (default: scenario 6 of the demo's test rendering, rendered if missing), ``--frames``.

Usage: python scripts/viewer_screenshot.py [--sequence <dir>] [--frames 8] [--rrd <file>]
       [--out docs/figures/viewer.png] [--size 1600x1000] [--wait 40]
"""

from __future__ import annotations

import argparse
import base64
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
import urllib.request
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


class DevTools:
    """Just enough of a WebSocket client (RFC 6455, text frames) to send DevTools commands."""

    def __init__(self, ws_url: str):
        host, _, path = ws_url.removeprefix("ws://").partition("/")
        h, _, port = host.partition(":")
        self.sock = socket.create_connection((h, int(port)), timeout=120)
        key = base64.b64encode(os.urandom(16)).decode()
        self.sock.sendall(f"GET /{path} HTTP/1.1\r\nHost: {host}\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
                          f"Sec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n\r\n".encode())  # fmt: skip
        head = b""
        while b"\r\n\r\n" not in head:
            head += self.sock.recv(1)
        if b" 101 " not in head.split(b"\r\n", 1)[0]:
            raise RuntimeError(f"DevTools refused the WebSocket: {head[:80]!r}")
        self.next_id = 0

    def _exact(self, n: int) -> bytes:
        out = b""
        while len(out) < n:
            chunk = self.sock.recv(n - len(out))
            if not chunk:
                raise RuntimeError("DevTools closed the connection")
            out += chunk
        return out

    def _send(self, text: str) -> None:
        data, mask = text.encode(), os.urandom(4)
        n = len(data)
        head = bytes([0x81]) + (bytes([0x80 | n]) if n < 126 else bytes([0x80 | 126]) + n.to_bytes(2, "big"))
        self.sock.sendall(head + mask + bytes(b ^ mask[i % 4] for i, b in enumerate(data)))

    def _message(self) -> str:
        parts = []
        while True:
            b0, b1 = self._exact(2)
            n = b1 & 0x7F
            if n == 126:
                n = int.from_bytes(self._exact(2), "big")
            elif n == 127:
                n = int.from_bytes(self._exact(8), "big")
            parts.append(self._exact(n))
            if b0 & 0x80:
                return b"".join(parts).decode()

    def call(self, method: str, **params) -> dict:
        self.next_id += 1
        self._send(json.dumps({"id": self.next_id, "method": method, "params": params}))
        while True:
            msg = json.loads(self._message())
            if msg.get("id") == self.next_id:
                if "error" in msg:
                    raise RuntimeError(f"DevTools {method}: {msg['error']}")
                return msg.get("result", {})


def screenshot(chromium: str, url: str, out: Path, size: str, wait: float, home: str) -> None:
    """Open ``url`` in headless Chromium, wait ``wait`` s, save a PNG of the page."""
    w, h = size.split("x")
    port = free_port()
    cmd = [chromium, "--headless=new", "--no-sandbox", "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
           "--hide-scrollbars", f"--window-size={w},{h}", f"--remote-debugging-port={port}",
           f"--user-data-dir={home}/chromium", "about:blank"]  # fmt: skip
    env = {**os.environ, "HOME": home}
    quiet = {"stdout": subprocess.DEVNULL, "stderr": subprocess.DEVNULL}
    browser = subprocess.Popen(cmd, env=env, start_new_session=True, **quiet)
    try:
        wait_for(port, 30)
        with urllib.request.urlopen(f"http://127.0.0.1:{port}/json") as r:
            page = next(t for t in json.load(r) if t.get("type") == "page")
        tools = DevTools(page["webSocketDebuggerUrl"])
        tools.call("Page.enable")
        tools.call("Page.navigate", url=url)
        time.sleep(wait)
        png = tools.call("Page.captureScreenshot", format="png")["data"]
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_bytes(base64.b64decode(png))
    finally:  # the browser's helper processes too
        os.killpg(browser.pid, signal.SIGTERM)
        browser.wait(10)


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
        serve = [rerun, "--serve-web", "--web-viewer-port", str(web), "--port", str(grpc), str(rrd)]
        server = subprocess.Popen(serve, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
        try:
            wait_for(web, 30)
            wait_for(grpc, 30)
            url = f"http://127.0.0.1:{web}/?url=rerun%2Bhttp://127.0.0.1:{grpc}/proxy"
            screenshot(chromium, url, a.out, a.size, a.wait, tmp)
        finally:  # the rerun command starts the viewer binary as a child: end the whole group
            os.killpg(server.pid, signal.SIGTERM)
            server.wait(10)
    print(f"wrote {a.out} ({url})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
