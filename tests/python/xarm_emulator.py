"""Starts `unibidex xarm-emulator` for the SDK tests (the `xarm_emulator` fixture of
conftest.py and the tests that need an emulator of their own).

The SDK hard-codes the controller ports (502, 30000-30003; its report parser even selects the
frame layout by port number), so each emulator binds its own loopback address (127.0.0.x) at the
real port numbers. Port 502 needs root (as in CI); without it the SDK tests are skipped.
"""

import json
import os
import subprocess
import tempfile
from pathlib import Path

import pytest
from xarm.core.config.x_config import XCONF
from xarm.wrapper import XArmAPI

ROOT = Path(__file__).resolve().parents[2]
BIN = Path(os.environ.get("UNIBIDEX_BIN", ROOT / "target" / "debug" / "unibidex"))

# Gravity torque of the xArm-7 (humble URDF) at q = 0, N·m: the Pinocchio/MuJoCo cross-checked
# value of the robot fact sheet, an independent reference for the emulator's model.
G_AT_ZERO = [0.0, -7.390, 0.0, 4.298, -7.1e-6, -0.968, 0.0]
REAL_PORTS = {"command": 502, "rt": 30000, "report": 30001, "rich": 30002, "real": 30003}


def ensure_binary():
    if not BIN.exists():
        subprocess.run(["cargo", "build", "-p", "unibidex-cli"], cwd=ROOT, check=True)


class Emulator:
    """One `unibidex xarm-emulator` process."""

    def __init__(self, initial_q=None):
        ensure_binary()
        self.proc = None
        base = 100 + os.getpid() % 100
        ports = REAL_PORTS
        for attempt in range(20):
            ip = f"127.0.0.{base + attempt}"
            args = [
                str(BIN), "xarm-emulator", "--bind", ip,
                "--port", str(ports["command"]), "--rt-port", str(ports["rt"]),
                "--report-port", str(ports["report"]), "--rich-port", str(ports["rich"]),
                "--real-port", str(ports["real"]),
            ]
            if initial_q is not None:
                args.append("--initial-q=" + ",".join(str(v) for v in initial_q))
            # The log goes to a file (a pipe nobody reads could fill up and stall the emulator).
            log = tempfile.TemporaryFile(mode="w+")
            proc = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=log, text=True)
            line = proc.stdout.readline()
            if line.startswith("{"):
                self.proc = proc
                self._log = log
                self.ip = ip
                self.listening = json.loads(line)["listening"]
                break
            proc.wait(timeout=5)
            log.close()
        assert self.proc is not None, "emulator did not start"
        assert XCONF.SocketConf.TCP_CONTROL_PORT == 502

    def api(self, **kwargs):
        arm = XArmAPI(self.ip, is_radian=True, **kwargs)
        assert arm.connected
        return arm

    def status(self):
        """The emulator's state read by our own CLI (`unibidex xarm status --json`)."""
        port = self.listening["command"].rsplit(":", 1)[1]
        out = subprocess.run(
            [str(BIN), "xarm", "status", "--ip", self.ip, "--port", port, "--json"],
            capture_output=True, text=True, check=True, timeout=10,
        )
        return json.loads(out.stdout)

    def log(self):
        """The emulator's log so far (stderr), ANSI colours removed."""
        self._log.flush()
        self._log.seek(0)
        import re

        return re.sub(r"\x1b\[[0-9;]*m", "", self._log.read())

    def close(self):
        self.proc.terminate()
        self.proc.wait(timeout=5)
        self._log.close()


NEEDS_ROOT = pytest.mark.skipif(
    os.geteuid() != 0, reason="the SDK only talks to port 502, which needs root to bind"
)


