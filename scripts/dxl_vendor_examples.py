#!/usr/bin/env python3
"""Runs ROBOTIS' own DynamixelSDK examples (`python/tests/protocol2_0`) against `unibidex
dxl-emulator`, as a peer's test suite.

The examples stay out of this repository: pass the directory that holds them, e.g. from a
checkout of github.com/ROBOTIS-GIT/DynamixelSDK:

    git --git-dir=DynamixelSDK.git archive HEAD python/tests/protocol2_0 | tar -x -C /tmp/dxl
    .venv/bin/python scripts/dxl_vendor_examples.py /tmp/dxl/python/tests/protocol2_0

Each example is copied with its port name (DEVICENAME, SERIAL_PORT, DEVICENAME1/2) pointed at an
emulator's pseudo-terminal started at the example's own BAUDRATE; nothing else is changed unless
`--patch-xl330-indirect` is given (the indirect example's addresses are the XM430's; the
XL330-M288's Indirect Data 1 is at 208, so on a real XL330 the example needs that edit too).
`--sdk-latency-ms` lengthens the SDK's reply timeout on a loaded host. The examples are
interactive: the harness answers their "Press any key" prompts through a pty
on stdin (a key per move, then ESC) and, for clear_multi_turn, presses SPACE once the servo
has turned a while.

An example passes when it ends by itself with status 0, printed no SDK failure
(`[TxRxResult]` other than success, `[RxPacketError]`, "failed", "Aborted", "unavailable") and
showed its expected outcome. Prints one line per example and the count; `--json` prints the
details.
"""

import argparse
import json
import os
import pty
import re
import select
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = [
    "ping",
    "broadcast_ping",
    "read_write",
    "sync_read_write",
    "bulk_read_write",
    "fast_sync_read",
    "fast_bulk_read",
    "indirect_address",
    "factory_reset",
    "clear_multi_turn",
    "reboot",
    "multi_port",
]
FAILURE = re.compile(
    r"\[TxRxResult\] (?!Communication success)|\[RxPacketError\]|failed|Failed|Aborted|"
    r"unavailable|Traceback|Press any key to terminate"
)
# What each example must print when it did what it says.
EXPECT = {
    "ping": r"ping Succeeded\. Dynamixel model number : \d+",
    "broadcast_ping": r"\[ID:001\] model version : \d+",
    "read_write": r"GoalPos:4095\s+PresPos:40[7-9]\d|GoalPos:4095\s+PresPos:409[0-5]",
    "sync_read_write": r"GoalPos:4095\s+PresPos:40[7-9]\d",
    "bulk_read_write": r"Present Position : 40[7-9]\d",
    "fast_sync_read": r"GoalPos:4095\s+PresPos:40[7-9]\d",
    "fast_bulk_read": r"Present Position: 40[7-9]\d\s+\[ID:002\] LED Value: 1",
    "indirect_address": r"GoalPos:4095\s+PresPos:40[7-9]\d",
    "factory_reset": r"DXL baudnum is now : 1",
    "clear_multi_turn": r"Present Position has been reset\. : (\d+)",
    "reboot": r"reboot Succeeded",
    "multi_port": r"GoalPos:4095\s+PresPos:40[7-9]\d",
}


class Emulator:
    def __init__(self, binary, baud, joint_model):
        self.proc = subprocess.Popen(
            [
                str(binary),
                "dxl-emulator",
                "--baud",
                str(baud),
                "--motion",
                "hold-work",
                "--joint-model",
                joint_model,
            ],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.DEVNULL,
            text=True,
        )
        self.path = self.proc.stdout.readline().strip()
        if not self.path.startswith("/dev/"):
            raise RuntimeError(f"emulator did not print its pty: {self.path!r}")

    def close(self):
        self.proc.terminate()
        try:
            self.proc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()


def patch(src, name, ports, patch_indirect, latency_ms):
    for var, path in ports.items():
        src, n = re.subn(
            rf"^(\s*{var}\s*=\s*)['\"][^'\"]*['\"]", rf"\g<1>'{path}'", src, flags=re.M
        )
        if n == 0:
            raise RuntimeError(f"{name}: no {var} to point at the emulator")
    if latency_ms is not None:
        # The SDK waits 2 × LATENCY_TIMER (16 ms, the FTDI default) + the wire time for a reply;
        # on a loaded host the emulator can be scheduled later than that.
        prelude = f"import dynamixel_sdk.port_handler as _ph\n_ph.LATENCY_TIMER = {latency_ms}\n"
        src = re.sub(r"^(from dynamixel_sdk import)", prelude + r"\1", src, count=1, flags=re.M)
    if patch_indirect and name == "indirect_address":
        # XL330-M288 e-Manual: Indirect Data 1 at 208 (the example's 224 is the XM430's).
        src = re.sub(r"(ADDR_INDIRECTDATA_FOR_WRITE\s*=\s*)224", r"\g<1>208", src, count=1)
        src = re.sub(r"(ADDR_INDIRECTDATA_FOR_READ\s*=\s*)229", r"\g<1>213", src, count=1)
    return src


def port_vars(src):
    names = [v for v in ("DEVICENAME1", "DEVICENAME2") if re.search(rf"^{v}\s*=", src, re.M)]
    if names:
        return names
    for v in ("DEVICENAME", "SERIAL_PORT"):
        if re.search(rf"^{v}\s*=", src, re.M):
            return [v]
    return []


def example_baud(src):
    # The first BAUDRATE assignment is the X-series branch (MY_DXL = 'X_SERIES').
    m = re.search(r"^\s*BAUDRATE\s*=\s*(\d+)", src, re.M)
    return int(m.group(1)) if m else 57600


def run_one(path, binary, joint_model, patch_indirect, latency_ms, timeout):
    name = path.stem
    src = path.read_text()
    vars_ = port_vars(src)
    baud = example_baud(src)
    emus = [Emulator(binary, baud, joint_model) for _ in vars_]
    out = []
    t0 = time.monotonic()
    try:
        ports = {v: e.path for v, e in zip(vars_, emus)}
        code = patch(src, name, ports, patch_indirect, latency_ms)
        with tempfile.TemporaryDirectory() as d:
            script = Path(d) / f"{name}.py"
            script.write_text(code)
            master, slave = pty.openpty()
            proc = subprocess.Popen(
                [sys.executable, "-u", str(script)],
                stdin=slave,
                stdout=subprocess.PIPE,
                stderr=subprocess.STDOUT,
                cwd=d,
            )
            os.close(slave)
            moves = 0
            text = ""
            seen = 0
            spin_since = None
            spaced = False
            # A key is sent a moment after its prompt: getch() puts the tty in raw mode with
            # TCSAFLUSH, which drops what arrived before. Unanswered for 3 s: sent again.
            pending = None
            while proc.poll() is None and time.monotonic() - t0 < timeout:
                r, _, _ = select.select([proc.stdout], [], [], 0.05)
                if r:
                    chunk = os.read(proc.stdout.fileno(), 65536).decode(errors="replace")
                    text += chunk
                    if pending and pending[2] and chunk.strip():
                        pending = None
                new = text[seen:]
                now = time.monotonic()
                if "Press any key to continue" in new or "Press any key to reboot" in new:
                    seen = len(text)
                    # Two moves (to the minimum, then to the maximum), then ESC.
                    key = b"a" if moves < 2 else b"\x1b"
                    if name == "clear_multi_turn":
                        key = b"a" if moves < 1 else b"\x1b"
                    if "reboot" in new:
                        key = b"a"
                    moves += 1
                    pending = [key, now + 0.3, False]
                elif "Press any key to terminate" in new:
                    seen = len(text)
                    pending = [b"a", now + 0.3, False]
                if pending and now >= pending[1]:
                    os.write(master, pending[0])
                    pending[1] = now + 3.0
                    pending[2] = True
                if name == "clear_multi_turn" and not spaced and "PresPos" in text:
                    spin_since = spin_since or now
                    if now - spin_since > 1.5:
                        os.write(master, b" ")
                        spaced = True
            timed_out = proc.poll() is None
            if timed_out:
                proc.kill()
            proc.wait()
            rest = proc.stdout.read()
            if rest:
                text += rest.decode(errors="replace")
            os.close(master)
            out = text
            rc = proc.returncode
    finally:
        for e in emus:
            e.close()
    elapsed = time.monotonic() - t0
    failures = sorted({m.group(0).strip() for m in FAILURE.finditer(out)})
    expect = re.search(EXPECT[name], out.replace("\r", "\n"))
    ok = not timed_out and rc == 0 and not failures and expect is not None
    if ok and name == "clear_multi_turn":
        ok = 0 <= int(expect.group(1)) < 4096
    why = []
    if timed_out:
        why.append(f"no end within {timeout:.0f} s")
    elif rc != 0:
        why.append(f"exit status {rc}")
    if failures:
        why.append("printed " + "; ".join(failures[:4]))
    if expect is None:
        why.append("expected outcome not shown")
    return {
        "example": name,
        "passed": ok,
        "seconds": round(elapsed, 2),
        "baud": baud,
        "why": ", ".join(why),
        "tail": out.replace("\r", "\n").strip().splitlines()[-6:],
    }


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("examples", type=Path, help="directory of the protocol2_0 examples")
    ap.add_argument(
        "--bin",
        type=Path,
        default=Path(os.environ.get("UNIBIDEX_BIN", ROOT / "target" / "debug" / "unibidex")),
    )
    ap.add_argument("--joint-model", default="xl330-m288", choices=["xl330-m288", "xm430-w350"])
    ap.add_argument("--patch-xl330-indirect", action="store_true")
    ap.add_argument(
        "--sdk-latency-ms",
        type=float,
        default=None,
        help="set the SDK's LATENCY_TIMER (default 16 ms) for a loaded host",
    )
    ap.add_argument("--only", nargs="*", default=None)
    ap.add_argument("--timeout", type=float, default=60.0)
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args()
    results = []
    for name in a.only or EXAMPLES:
        p = a.examples / f"{name}.py"
        if not p.exists():
            print(f"{name}: missing in {a.examples}", file=sys.stderr)
            continue
        r = run_one(
            p, a.bin, a.joint_model, a.patch_xl330_indirect, a.sdk_latency_ms, a.timeout
        )
        results.append(r)
        mark = "pass" if r["passed"] else "FAIL"
        print(f"{mark} {name:18} {r['seconds']:6.2f} s  {r['why']}", flush=True)
    n = sum(r["passed"] for r in results)
    print(f"{n} of {len(results)} examples passed ({a.joint_model})")
    if a.json:
        print(json.dumps(results, indent=1))
    return 0 if n == len(results) else 1


if __name__ == "__main__":
    sys.exit(main())
