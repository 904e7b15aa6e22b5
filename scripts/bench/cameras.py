#!/usr/bin/env python3
"""Cameras during a real-time session: tick lateness with and without three simulated cameras,
and the CPU share of each camera's renderer, video track and encoder.

Runs `unibidex sim --realtime --record DIR` (release build) alternately with `--cameras none`
and with the three default simulated cameras (640×480, 30 fps), ROUNDS times each, sampling
per-thread and per-child CPU time from /proc while it runs. Prints one JSON object per run and a
summary. Usage: python3 scripts/bench/cameras.py [--bin target/release/unibidex]
[--duration 30] [--rounds 2]
"""

import argparse
import json
import os
import shutil
import subprocess
import tempfile
import time
from pathlib import Path

TICK = os.sysconf("SC_CLK_TCK")


def cpu_of_stat(path):
    try:
        text = Path(path).read_text()
    except OSError:
        return None
    name = text[text.index("(") + 1 : text.rindex(")")]
    fields = text[text.rindex(")") + 2 :].split()
    return name, (int(fields[11]) + int(fields[12])) / TICK


def sample(pid):
    """CPU seconds per thread name of `pid`, and per ffmpeg child (by the camera in its args)."""
    out = {}
    for t in Path(f"/proc/{pid}/task").glob("*"):
        r = cpu_of_stat(t / "stat")
        if r:
            out[f"thread:{r[0]}"] = out.get(f"thread:{r[0]}", 0.0) + r[1]
    for p in Path("/proc").glob("[0-9]*"):
        try:
            st = (p / "stat").read_text()
            ppid = int(st[st.rindex(")") + 2 :].split()[1])
        except (OSError, ValueError, IndexError):
            continue
        if ppid != pid:
            continue
        try:
            args = (p / "cmdline").read_bytes().split(b"\0")
        except OSError:
            continue
        cam = next((a.decode() for a in args if a.endswith(b".mp4")), "")
        cam = Path(cam).name.rsplit("-", 1)[0] if cam else "other"
        r = cpu_of_stat(p / "stat")
        if r:
            key = f"ffmpeg:{cam}:{p.name}"
            out[key] = r[1]
    return out


def run(binary, duration, cameras):
    d = Path(tempfile.mkdtemp(prefix="unibidex-cam-bench-"))
    cmd = [binary, "sim", "--realtime", "--duration", str(duration), "--record", str(d / "ds"),
           "--json", "--cameras", cameras]
    t0 = time.time()
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    seen = {}
    while p.poll() is None:
        for k, v in sample(p.pid).items():
            seen[k] = max(seen.get(k, 0.0), v)
        time.sleep(0.25)
    out, err = p.communicate()
    wall = time.time() - t0
    shutil.rmtree(d, ignore_errors=True)
    if p.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} failed: {err}")
    summary = json.loads(out.strip().splitlines()[-1])
    lat = summary["loop"]["tick_lateness_ns"]
    share = {}
    for k, v in seen.items():
        kind, rest = k.split(":", 1)
        if kind == "thread" and rest.startswith("cam-"):
            share.setdefault(rest[4:], {})["render"] = v / duration
        elif kind == "thread" and rest.startswith("unibidex-video-"):
            share.setdefault(rest[len("unibidex-video-"):], {})["track"] = v / duration
        elif kind == "ffmpeg":
            cam = rest.split(":")[0]
            s = share.setdefault(cam, {})
            s["encoder"] = s.get("encoder", 0.0) + v / duration
    return {
        "cameras": cameras,
        "p50_us": lat["p50"] / 1e3,
        "p99_us": lat["p99"] / 1e3,
        "overruns": summary["loop"]["overruns"],
        "wall_s": round(wall, 1),
        "cpu_share": share,
        "camera_lines": [l for l in err.splitlines() if l.startswith(("camera ", "recorded"))],
    }


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--bin", default="target/release/unibidex")
    ap.add_argument("--duration", type=float, default=30.0)
    ap.add_argument("--rounds", type=int, default=2)
    a = ap.parse_args()
    results = []
    for r in range(a.rounds):
        for cams in ("none", "all"):
            res = run(a.bin, a.duration, cams)
            res["round"] = r
            print(json.dumps(res), flush=True)
            results.append(res)
    for cams in ("none", "all"):
        p99 = sorted(x["p99_us"] for x in results if x["cameras"] == cams)
        print(f"{cams:>5}: tick lateness p99 {p99} µs")


if __name__ == "__main__":
    main()
