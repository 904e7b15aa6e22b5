"""The official ROBOTIS dynamixel-sdk (PyPI) as a real peer of `unibidex dxl-emulator`.

The SDK pings, reads, sync-reads, bulk-reads and writes the emulated servos through the
emulator's pseudo-terminal; the Rust driver (`unibidex leader scan/calibrate/check`) reads the
same values through the same pty.
"""

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from dynamixel_sdk import (
    COMM_SUCCESS,
    GroupBulkRead,
    GroupSyncRead,
    GroupSyncWrite,
    PacketHandler,
    PortHandler,
)

ROOT = Path(__file__).resolve().parents[2]
BIN = Path(os.environ.get("UNIBIDEX_BIN", ROOT / "target" / "debug" / "unibidex"))
IDS = list(range(1, 9))
BAUD = 1_000_000


def _ensure_binary():
    if not BIN.exists():
        subprocess.run(
            ["cargo", "build", "-p", "unibidex-cli"], cwd=ROOT, check=True, timeout=1800
        )


class Emulator:
    def __init__(self, *args):
        _ensure_binary()
        self.proc = subprocess.Popen(
            [str(BIN), "dxl-emulator", *args],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        line = self.proc.stdout.readline().strip()
        assert line.startswith("/dev/"), f"first line should be the pty path, got {line!r}"
        self.path = line

    def command(self, text):
        self.proc.stdin.write(text + "\n")
        self.proc.stdin.flush()
        time.sleep(0.1)

    def close(self):
        self.proc.terminate()
        try:
            self.proc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()


@pytest.fixture()
def emulator():
    emu = Emulator("--baud", str(BAUD), "--motion", "hold-work", "--seed", "4")
    yield emu
    emu.close()


@pytest.fixture(params=[57_600, BAUD], ids=["57600", "1M"])
def emulator_at(request):
    emu = Emulator("--baud", str(request.param), "--motion", "hold-work", "--seed", "4")
    emu.baud = request.param
    yield emu
    emu.close()


def sdk_port(path, baud=BAUD):
    port = PortHandler(path)
    assert port.openPort()
    assert port.setBaudRate(baud)
    return port, PacketHandler(2.0)


def signed32(v):
    return v - (1 << 32) if v & 0x80000000 else v


def rust(*args, check=True):
    r = subprocess.run(
        [str(BIN), *args], capture_output=True, text=True, timeout=60
    )
    if check:
        assert r.returncode == 0, r.stderr
    return r


def test_sdk_ping_read_sync_read_match_rust_driver(emulator_at):
    emulator = emulator_at
    port, ph = sdk_port(emulator.path, emulator.baud)
    try:
        sdk = {}
        for i in IDS:
            model, res, err = ph.ping(port, i)
            assert res == COMM_SUCCESS and err == 0, ph.getTxRxResult(res)
            assert model == 1200
            pos, res, err = ph.read4ByteTxRx(port, i, 132)
            assert res == COMM_SUCCESS and err == 0
            fw, res, err = ph.read1ByteTxRx(port, i, 6)
            assert res == COMM_SUCCESS
            sdk[i] = {"model": model, "position": signed32(pos), "firmware": fw}

        # Broadcast ping finds all eight.
        found, res = ph.broadcastPing(port)
        assert res == COMM_SUCCESS
        assert sorted(found) == IDS and all(v[0] == 1200 for v in found.values())

        # Sync Read of Present Position, and GELLO's Sync Read @128 x8 (velocity + position).
        gsr = GroupSyncRead(port, ph, 132, 4)
        for i in IDS:
            assert gsr.addParam(i)
        assert gsr.txRxPacket() == COMM_SUCCESS
        for i in IDS:
            assert gsr.isAvailable(i, 132, 4)
            assert signed32(gsr.getData(i, 132, 4)) == sdk[i]["position"]
        gello = GroupSyncRead(port, ph, 128, 8)
        for i in IDS:
            gello.addParam(i)
        assert gello.txRxPacket() == COMM_SUCCESS
        for i in IDS:
            assert signed32(gello.getData(i, 132, 4)) == sdk[i]["position"]
            assert signed32(gello.getData(i, 128, 4)) == 0  # held still

        # Bulk Read of different fields.
        gbr = GroupBulkRead(port, ph)
        assert gbr.addParam(1, 132, 4)
        assert gbr.addParam(2, 0, 2)
        assert gbr.addParam(3, 146, 1)
        assert gbr.txRxPacket() == COMM_SUCCESS
        assert signed32(gbr.getData(1, 132, 4)) == sdk[1]["position"]
        assert gbr.getData(2, 0, 2) == 1200
    finally:
        port.closePort()

    # The Rust driver reads the same servos through the same pty.
    # Without --baud, scan finds the servos' baud rate itself.
    out = json.loads(rust("leader", "scan", "--port", emulator.path, "--json").stdout)
    servos = {s["id"]: s for s in out["servos"]}
    assert sorted(servos) == IDS
    for i in IDS:
        assert servos[i]["model"] == sdk[i]["model"]
        assert servos[i]["firmware"] == sdk[i]["firmware"]
        assert servos[i]["present_position"] == sdk[i]["position"], i
        assert servos[i]["baud"] == emulator.baud


def test_sdk_writes_are_seen_by_the_servos(emulator):
    port, ph = sdk_port(emulator.path)
    try:
        # A 4-byte value whose bytes are FF FF FD FF (-131 073, within Homing Offset's ±1 044 479;
        # the Python SDK sends it unstuffed; the servo and the SDK's own receive path still agree
        # on the value). Homing Offset is EEPROM: torque is off here.
        res, err = ph.write4ByteTxRx(port, 2, 20, 0xFFFDFFFF)
        assert res == COMM_SUCCESS and err == 0
        v, res, err = ph.read4ByteTxRx(port, 2, 20)
        assert res == COMM_SUCCESS and v == 0xFFFDFFFF
        res, err = ph.write4ByteTxRx(port, 2, 20, 0)
        assert res == COMM_SUCCESS and err == 0
        # Profile Velocity's range is 0..32 767: a value past it is a Data Range Error.
        res, err = ph.write4ByteTxRx(port, 2, 112, 0x00FDFFFF)
        assert res == COMM_SUCCESS and err & 0x7F == 4

        # Current mode, then goal currents with one Sync Write (FACTR's haptic path).
        for i in IDS:
            res, err = ph.write1ByteTxRx(port, i, 11, 0)
            assert res == COMM_SUCCESS and err == 0
        gsw = GroupSyncWrite(port, ph, 102, 2)
        currents = [50, -50, 100, -100, 200, 0, 300, 0]
        for i, c in zip(IDS, currents):
            assert gsw.addParam(i, list((c & 0xFFFF).to_bytes(2, "little")))
        assert gsw.txPacket() == COMM_SUCCESS
        for i, c in zip(IDS, currents):
            v, res, err = ph.read2ByteTxRx(port, i, 102)
            assert res == COMM_SUCCESS
            assert (v - 65536 if v & 0x8000 else v) == c

        # Servo errors come back in the status error byte.
        res, err = ph.write1ByteTxRx(port, 1, 11, 2)  # mode 2 does not exist
        assert res == COMM_SUCCESS and err & 0x7F == 4  # data range
        res, err = ph.write2ByteTxRx(port, 1, 126, 0)  # Present Current is read-only
        assert err & 0x7F == 7  # access
    finally:
        port.closePort()


def test_silent_servo_is_named(emulator):
    emulator.command("silent 5")
    port, ph = sdk_port(emulator.path)
    try:
        _, res, _ = ph.ping(port, 5)
        assert res != COMM_SUCCESS
        _, res, _ = ph.ping(port, 4)
        assert res == COMM_SUCCESS
    finally:
        port.closePort()
    # The Rust driver's error names the servo that did not answer.
    r = subprocess.run(
        [str(BIN), "leader", "calibrate", "--port", emulator.path, "--baud", str(BAUD),
         "--calib", "/nonexistent/x.toml"],
        capture_output=True, text=True, timeout=60, stdin=subprocess.DEVNULL,
    )
    assert r.returncode != 0
    assert "servo 5 did not answer Ping" in r.stderr, r.stderr
    emulator.command("clear")


def _wait_for(stream, text, timeout=20.0):
    deadline = time.time() + timeout
    seen = []
    while time.time() < deadline:
        line = stream.readline()
        if not line:
            break
        seen.append(line)
        if text in line:
            return "".join(seen)
    raise AssertionError(f"{text!r} not seen; got {''.join(seen)!r}")


def test_calibrate_check_and_refuse(tmp_path):
    emu = Emulator("--baud", str(BAUD), "--motion", "hold-calib", "--seed", "9")
    cal_file = tmp_path / "leader.toml"
    try:
        p = subprocess.Popen(
            [str(BIN), "leader", "calibrate", "--port", emu.path, "--baud", str(BAUD), "--calib", str(cal_file)],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        _wait_for(p.stdout, "Press Enter")
        p.stdin.write("\n")
        p.stdin.flush()
        _wait_for(p.stdout, "Press Enter")
        emu.command("motion hold-check")
        p.stdin.write("\n")
        p.stdin.flush()
        out, err = p.communicate(timeout=30)
        assert p.returncode == 0, err
        assert "saved to" in out
        text = cal_file.read_text()
        assert "signs = [" in text
        assert emu.path in text  # keyed by the adapter (a pty has no USB serial number)
        # GELLO's xArm signs.
        import tomllib

        doc = tomllib.loads(text)
        (entry,) = doc["adapters"].values()
        assert entry["signs"] == [1.0, -1.0, 1.0, 1.0, 1.0, -1.0, 1.0]

        # The check passes in the check pose, after a power cycle too.
        emu.command("power-cycle")
        r = rust("leader", "check", "--port", emu.path, "--calib", str(cal_file), "--json")
        assert "matches the check pose" in r.stdout
        # Streaming reads map the check pose (within the 2° assembly errors), with FK.
        r = rust("leader", "read", "--port", emu.path, "--calib", str(cal_file), "--count", "3",
                 "--period-ms", "10", "--json")
        rows = [json.loads(l) for l in r.stdout.splitlines()]
        assert len(rows) == 3
        check = [1.5707963, 1.5707963, 1.5707963, 3.1415927, 1.5707963, 0.0, 1.5707963]
        for row in rows:
            assert all(abs(a - b) < 0.045 for a, b in zip(row["q"], check)), row
            assert row["gripper"] > 0.95
            assert len(row["tool_xyz"]) == 3
        # In the wrong pose, check refuses with what to do.
        emu.command("motion hold-calib")
        r = rust("leader", "check", "--port", emu.path, "--calib", str(cal_file), check=False)
        assert r.returncode != 0
        assert "check pose" in r.stderr and "calibrate" in r.stderr
    finally:
        emu.close()
