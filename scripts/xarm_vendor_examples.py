#!/usr/bin/env python3
"""Runs UFACTORY's own xArm-Python-SDK examples (`example/wrapper`) against `unibidex
xarm-emulator`, as a peer's test suite.

The examples stay out of this repository: pass the directory that holds them, e.g. from a
checkout of github.com/xArm-Developer/xArm-Python-SDK:

    git --git-dir=xArm-Python-SDK.git archive HEAD example/wrapper | tar -x -C /tmp/xarm
    .venv/bin/python scripts/xarm_vendor_examples.py /tmp/xarm/example/wrapper

The examples that apply to a bare xArm-7 are run: `common/` without the force-torque sensor
(8000-8010), the linear motor (9000), the BIO gripper (5009), the empty template (0000) and the
protocol-dump variant of 3004 (get_report_data_with_protocol), plus `xarm7/`: 41 programs. Each
runs unchanged, with the emulator's address as its first argument and in `../robot.conf`
(where some read it), against a fresh emulator on
its own loopback address at the real ports (502, 30000-30003; binding 502 needs root). The SDK
is the one of the Python running this script (the `.venv` has xarm-python-sdk).

An example passes when it ends by itself with status 0 within the time limit and printed no
failure: no traceback, no SDK error line (`[ERROR]`, which the SDK logs for every API call that
returns a code other than 0) and no non-zero `code`/`ret` it prints itself. The examples whose
main loop runs as long as the arm is connected (tool GPIO polling, servo loops, report
printing, task feedback) pass when they ran for `--endless-seconds` without a failure; those
that can fail silently must also print their expected outcome (`EXPECT`). The counter example
(100 cycles of 12 moves, half an hour on a real arm too) passes when it ran for the time limit
without a failure and its counter went up. Prints one line per
example with the reason of each failure and the count; `--json` prints the details.
"""

import argparse
import json
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
EXCLUDED = {
    "0000-template": "an empty template",
    "5009-set_bio_gripper": "BIO gripper (not an xArm Gripper)",
    "8000-load_identify_current": "force-torque sensor",
    "8001-force_tech": "force-torque sensor",
    "8002-admittance_control": "force-torque sensor",
    "8003-force_control": "force-torque sensor",
    "8004-load_identify": "force-torque sensor",
    "8005-read_force_data": "force-torque sensor",
    "8006-save_force_zero": "force-torque sensor",
    "8010-get_ft_sensor_config": "force-torque sensor",
    "9000-set_linear_motor": "linear motor",
    "get_report_data_with_protocol": "a protocol-dump variant of 3004",
}
# Examples whose main loop runs while the arm is connected.
ENDLESS = {
    "3004-get_report_data",
    "3005-task_feedback",
    "5000-set_tgpio_modbus",
    "5001-get_tgpio_digital",
    "5002-get_tgpio_analog",
    "7001-servo_j",
    "7002-servo_cartesian",
}
# Examples that take far longer than the time limit on a real arm too (100 cycles of 12 moves):
# they pass when they ran for the limit without a failure and showed their outcome.
LONG = {"1007-counter"}
# What an example must print when it did what it says (where a silent failure is possible).
EXPECT = {
    "3005-task_feedback": r"\[FB\] motion task \d+ execution completed",
    "1007-counter": r"counter val: [1-9]",
}
FAILURE = re.compile(
    r"Traceback \(most recent call last\)|\[ERROR\][^\n]*|"
    r"\b(?:code|ret)\s*[=:]\s*(?!0\b)-?\d+[^\n]*"
)
PORTS = {"command": 502, "rt": 30000, "report": 30001, "rich": 30002, "real": 30003}


class Emulator:
    def __init__(self, binary, index):
        self.proc = None
        base = 20 + (os.getpid() + index) % 200
        for attempt in range(20):
            ip = f"127.0.1.{(base + attempt) % 250 + 1}"
            args = [
                str(binary), "xarm-emulator", "--bind", ip,
                "--port", str(PORTS["command"]), "--rt-port", str(PORTS["rt"]),
                "--report-port", str(PORTS["report"]), "--rich-port", str(PORTS["rich"]),
                "--real-port", str(PORTS["real"]),
            ]
            proc = subprocess.Popen(
                args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
            )
            line = proc.stdout.readline()
            if line.startswith("{"):
                self.proc = proc
                self.ip = ip
                return
            proc.wait(timeout=5)
        raise RuntimeError("emulator did not start (binding port 502 needs root)")

    def log_tail(self, n=4):
        return self.warnings[-n:] if hasattr(self, "warnings") else []

    def close(self):
        self.proc.terminate()
        try:
            _, err = self.proc.communicate(timeout=5)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            _, err = self.proc.communicate()
        # The SDK asks for SET_FEEDBACK_TYPE around every wait; keep the other warnings.
        self.warnings = [
            re.sub(r"\x1b\[[0-9;]*m", "", l).strip()
            for l in (err or "").splitlines()
            if "WARN" in l and "SET_FEEDBACK_TYPE" not in l
        ]


def run_one(path, binary, index, timeout, endless_s):
    name = path.stem
    emu = Emulator(binary, index)
    t0 = time.monotonic()
    endless = name in ENDLESS
    limit = endless_s if endless else timeout
    with tempfile.TemporaryDirectory() as d:
        # The examples read the address from ../robot.conf (relative to where they run) when
        # it is not their first argument.
        (Path(d) / "robot.conf").write_text(f"[xArm]\nip = {emu.ip}\n")
        (Path(d) / path.parent.name).mkdir()
        script = Path(d) / path.parent.name / path.name
        script.write_text(path.read_text())
        proc = subprocess.Popen(
            [sys.executable, "-u", str(script), emu.ip],
            stdin=subprocess.DEVNULL,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            cwd=script.parent,
            text=True,
            errors="replace",
        )
        try:
            out, _ = proc.communicate(timeout=limit)
            timed_out = False
        except subprocess.TimeoutExpired:
            proc.terminate()
            try:
                out, _ = proc.communicate(timeout=5)
            except subprocess.TimeoutExpired:
                proc.kill()
                out, _ = proc.communicate()
            timed_out = True
    emu.close()
    elapsed = time.monotonic() - t0
    rc = proc.returncode
    failures = []
    for m in FAILURE.finditer(out):
        f = m.group(0).strip()
        if f not in failures:
            failures.append(f)
    why = []
    if timed_out and not endless and name not in LONG:
        why.append(f"no end within {timeout:.0f} s")
    elif not timed_out and rc != 0:
        why.append(f"exit status {rc}")
    elif endless and not timed_out:
        why.append(f"ended after {elapsed:.1f} s (status {rc}) instead of looping")
    if failures:
        why.append("printed " + " | ".join(failures[:3]))
    if name in EXPECT and not re.search(EXPECT[name], out):
        why.append("expected outcome not shown")
    ok = not why
    return {
        "example": name,
        "passed": ok,
        "seconds": round(elapsed, 1),
        "why": "; ".join(why),
        "emulator_warnings": emu.log_tail(),
        "tail": out.strip().splitlines()[-6:],
    }


def examples_in(root):
    found = []
    for sub in ("common", "xarm7"):
        for p in sorted((root / sub).glob("*.py")):
            if p.stem not in EXCLUDED:
                found.append(p)
    return found


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("examples", type=Path, help="the SDK's example/wrapper directory")
    ap.add_argument(
        "--bin",
        type=Path,
        default=Path(os.environ.get("UNIBIDEX_BIN", ROOT / "target" / "debug" / "unibidex")),
    )
    ap.add_argument("--only", nargs="*", default=None, help="example names (file stems)")
    ap.add_argument("--timeout", type=float, default=150.0)
    ap.add_argument("--endless-seconds", type=float, default=8.0)
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args()
    paths = examples_in(a.examples)
    if a.only:
        paths = [p for p in paths if p.stem in a.only]
    results = []
    for i, p in enumerate(paths):
        r = run_one(p, a.bin, i, a.timeout, a.endless_seconds)
        results.append(r)
        mark = "pass" if r["passed"] else "FAIL"
        print(f"{mark} {p.parent.name}/{r['example']:40} {r['seconds']:6.1f} s  {r['why']}", flush=True)
    n = sum(r["passed"] for r in results)
    print(f"{n} of {len(results)} examples passed")
    if a.json:
        print(json.dumps(results, indent=1))
    return 0 if n == len(results) else 1


if __name__ == "__main__":
    sys.exit(main())
