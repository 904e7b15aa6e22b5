#!/usr/bin/env python3
"""Viewers of the live view against the control loop: tick lateness of a 250 Hz real-time
`unibidex sim --view` session with no viewer, with ten viewers at once, with one viewer on a slow
link, and with a viewer that keeps connecting and disconnecting without a goodbye.

Each case is its own session (`--duration` s), the cases alternate `--rounds` times, and the
lateness comes from each session's own summary (`loop.tick_lateness_ns`, an HDR histogram).
Viewers are plain WebSocket clients of `/ws?hz=60` (no browser: what loads the server is the
state stream, not the page's drawing). Prints one JSON object per session and a summary.
Usage: python3 scripts/bench/viewers.py [--bin target/release/unibidex] [--duration 15]
[--rounds 2] [--port 8190]
"""

import argparse
import base64
import json
import os
import socket
import subprocess
import threading
import time


def connect(port, hz=60, rcvbuf=None):
    """A WebSocket viewer of the live view: the upgraded socket, or None while the server is not
    up yet."""
    s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    if rcvbuf:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, rcvbuf)
    s.settimeout(2.0)
    try:
        s.connect(("127.0.0.1", port))
    except OSError:
        s.close()
        return None
    key = base64.b64encode(os.urandom(16)).decode()
    s.sendall(
        (
            f"GET /ws?hz={hz} HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nUpgrade: websocket\r\n"
            f"Connection: Upgrade\r\nSec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n\r\n"
        ).encode()
    )
    head = b""
    while b"\r\n\r\n" not in head:
        try:
            chunk = s.recv(4096)
        except OSError:
            chunk = b""
        if not chunk:
            s.close()
            return None
        head += chunk
    if not head.startswith(b"HTTP/1.1 101"):
        s.close()
        raise SystemExit(f"the view refused a viewer: {head.splitlines()[0]!r}")
    return s


class Viewers:
    """The viewers of one case, each on its own thread, until `stop`."""

    def __init__(self, port, case):
        self.port, self.case = port, case
        self.stop = threading.Event()
        self.bytes = 0
        self.connects = 0
        self.lock = threading.Lock()
        self.threads = []

    def _wait_connect(self, **kw):
        while not self.stop.is_set():
            s = connect(self.port, **kw)
            if s:
                with self.lock:
                    self.connects += 1
                return s
            time.sleep(0.05)
        return None

    def _read(self, s, nbytes, pause):
        """Reads `nbytes` at a time from `s` (pausing `pause` s before each read) until stopped
        or closed, counting what arrives."""
        while s and not self.stop.is_set():
            if pause:
                time.sleep(pause)
            try:
                n = len(s.recv(nbytes))
            except socket.timeout:
                continue
            except OSError:
                break
            if n == 0:
                break
            with self.lock:
                self.bytes += n
        if s:
            s.close()

    def _reader(self):
        self._read(self._wait_connect(), 65536, 0.0)

    def _slow(self):
        # A slow link: a small receive buffer, 2 kB read every 100 ms (about 20 kB/s).
        self._read(self._wait_connect(rcvbuf=4096), 2048, 0.1)

    def _churn(self):
        # Connect, take a few updates, drop the connection without a close frame, again.
        while not self.stop.is_set():
            s = self._wait_connect()
            if not s:
                return
            end = time.time() + 0.2
            while time.time() < end:
                try:
                    n = len(s.recv(65536))
                except OSError:
                    break
                with self.lock:
                    self.bytes += n
            s.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, b"\x01\x00\x00\x00\x00\x00\x00\x00")
            s.close()

    def start(self):
        kinds = {"none": [], "ten": [self._reader] * 10, "slow": [self._slow], "churn": [self._churn]}
        for f in kinds[self.case]:
            t = threading.Thread(target=f, daemon=True)
            t.start()
            self.threads.append(t)

    def finish(self):
        self.stop.set()
        for t in self.threads:
            t.join(timeout=5)


def run(binary, duration, case, port):
    cmd = [binary, "sim", "--realtime", "--duration", str(duration), "--json", "--view",
           "--view-port", str(port)]
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    v = Viewers(port, case)
    v.start()
    out, err = p.communicate()
    v.finish()
    if p.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} failed: {err}")
    s = json.loads(out.strip().splitlines()[-1])
    lat = s["loop"]["tick_lateness_ns"]
    return {
        "case": case,
        "p50_us": lat["p50"] / 1e3,
        "p99_us": lat["p99"] / 1e3,
        "p999_us": lat["p999"] / 1e3,
        "max_us": lat["max"] / 1e3,
        "overruns": s["loop"]["overruns"],
        "scheduling": s["loop"]["scheduling"],
        "viewer_connects": v.connects,
        "viewer_kB": round(v.bytes / 1e3, 1),
    }


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--bin", default="target/release/unibidex")
    ap.add_argument("--duration", type=float, default=15.0)
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--port", type=int, default=8190)
    a = ap.parse_args()
    cases = ("none", "ten", "slow", "churn")
    results = []
    for r in range(a.rounds):
        for case in cases:
            res = run(a.bin, a.duration, case, a.port)
            res["round"] = r
            print(json.dumps(res), flush=True)
            results.append(res)
    for case in cases:
        rs = [x for x in results if x["case"] == case]
        p99 = sorted(x["p99_us"] for x in rs)
        kb = sorted(x["viewer_kB"] for x in rs)
        print(f"{case:>5}: tick lateness p99 {p99} µs; viewers received {kb} kB")


if __name__ == "__main__":
    main()
