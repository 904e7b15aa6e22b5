#!/usr/bin/env python3
"""Writes the seed inputs of every fuzz target into fuzz/corpus/<target>/ (seed-* files).

Seeds are real, valid inputs: protocol vectors of the crates' tests, pose frames in the page's
wire format, traffic captured from the xArm controller emulator, Linux input events of a 3-pedal
switch, the shipped URDF and config files, replay lines of the README, a raw log recorded by
`unibidex sim --record` and small JPEGs from ffmpeg. The fuzzer's own finds are kept beside them
after `cargo fuzz cmin`.

    python3 fuzz/seed_corpus.py target/release/unibidex
"""

import json
import math
import os
import shutil
import socket
import struct
import subprocess
import sys
import tempfile
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
CORPUS = os.path.join(ROOT, "fuzz", "corpus")


def put(target, name, data):
    d = os.path.join(CORPUS, target)
    os.makedirs(d, exist_ok=True)
    if isinstance(data, str):
        data = data.encode()
    with open(os.path.join(d, "seed-" + name), "wb") as f:
        f.write(data)


def hexb(s):
    return bytes.fromhex("".join(c for c in s if c in "0123456789abcdefABCDEF"))


# --- WebXR pose frames (protocol.rs: 112 bytes, little-endian) ---------------------------------
def hand(present, tracked, pos=(0, 0, 0), quat=(0, 0, 0, 1), buttons=0, trig=0.0, sq=0.0, stick=(0.0, 0.0), emulated=False):
    flags = (1 if present else 0) | (2 if tracked else 0) | (4 if emulated else 0)
    return struct.pack("<BBH3f4f4f", flags, 0, buttons, *pos, *quat, trig, sq, *stick)


def frame(seq, t_ms, left, right, desktop=False):
    return struct.pack("<BBHId", 1, 1, 1 if desktop else 0, seq, t_ms) + left + right


def webxr():
    q = (0.0, math.sin(0.15), 0.0, math.cos(0.15))
    l = hand(True, True, (0.2, 1.1, -0.35), q, buttons=0b10011, trig=0.25, sq=1.0, stick=(-0.5, 0.5))
    r = hand(True, True, (-0.2, 1.1, -0.35), q, sq=0.9)
    put("webxr_frame", "tracked", frame(7, 1234.5, l, r))
    put("webxr_frame", "one-lost", frame(8, 1245.6, l, hand(True, False)))
    put("webxr_frame", "desktop", frame(1, 10.0, l, r, desktop=True))
    put("webxr_frame", "emulated", frame(2, 20.0, hand(True, True, (0.1, 1.0, -0.3), q, emulated=True), r))
    # A short stream: engage, record toggle (A = button 4 on the right), release.
    s = b""
    for i in range(6):
        sq = 1.0 if 1 <= i <= 4 else 0.0
        b = 1 << 4 if i == 3 else 0
        s += frame(100 + i, 2000.0 + 11.1 * i, hand(True, True, (0.2 + 0.01 * i, 1.1, -0.35), q, sq=sq), hand(True, True, (-0.2, 1.1, -0.35), q, buttons=b, sq=sq))
    put("webxr_frame", "stream", s)
    msgs = [
        {"t": "hello", "mode": "immersive-ar", "ua": "Mozilla/5.0 (X11; Linux x86_64; Quest 3) OculusBrowser/35.2"},
        {"t": "pong", "s": 123456789, "c": 1234.5},
        {"t": "haptic_ack", "hand": "right", "id": 3, "ok": True},
        {"t": "mode", "mode": "desktop"},
    ]
    for m in msgs:
        put("webxr_control", m["t"], json.dumps(m))
    put("webxr_control", "session", "\n".join(json.dumps(m) for m in msgs))


# --- Dynamixel (packet_vectors.rs) ----------------------------------------------------------------
DXL = [
    "ff ff fd 00 01 03 00 01 19 4e",
    "ff ff fd 00 01 07 00 55 00 b0 04 2e ed 54",
    "ff ff fd 00 01 08 00 55 00 00 08 00 00 1c 38",
    "ff ff fd 00 03 06 00 55 00 e7 ff e8 89",
    "ff ff fd 00 fe 0f 00 8a 84 00 04 00 01 02 03 04 05 06 07 08 90 b5",
    "ff ff fd 00 fe 12 00 83 74 00 04 00 01 ff ff fd fd 00 02 00 08 00 00 db 98",
    "ff ff fd 00 01 0a 00 03 74 00 ff ff fd fd 00 21 e7",
]


def dynamixel():
    for i, v in enumerate(DXL):
        put("dynamixel", f"vector-{i}", hexb(v))
    put("dynamixel", "noise-then-status", b"\x00\xff\xfe" + hexb(DXL[1]) + hexb(DXL[2]))


# --- xArm: vectors and emulator traffic ------------------------------------------------------------
XARM = [
    "00 01 00 02 00 01 01",
    "00 02 00 03 00 03 0b 08 01",
    "00 13 00 03 00 1e 2a 00 cdcccc3d cdcc4cbe 9a99993e cdcccc3e 000000bf 9a99193f 333333bf",
    "00 16 00 03 00 1e 37 00 0000c03f 000010c0 00004040 000090c0 0000403f 000000be 0000803d",
    "00 29 00 03 00 0a 7c 00 09 08 03 04 000001a4",
]


def read_exact(s, n):
    b = b""
    while len(b) < n:
        c = s.recv(n - len(b))
        if not c:
            break
        b += c
    return b


def xarm(binary):
    for i, v in enumerate(XARM):
        put("xarm", f"vector-{i}", hexb(v))
    v = hexb("00 01 00 02 00 2a 01 00") + b"7,3,XI1304000001,AC1304000001,v2.6.0"
    put("xarm", "version", v + b"\0" * (6 + 0x2A - len(v)))
    ip = "127.0.0.9"
    p = subprocess.Popen([binary, "xarm-emulator", "--bind", ip, "--duration", "20"], stderr=subprocess.DEVNULL)
    try:
        for _ in range(100):
            try:
                socket.create_connection((ip, 502), timeout=0.2).close()
                break
            except OSError:
                time.sleep(0.1)
        # Report frames, prefixed with the kind index the target reads from the first byte.
        for k, (port, size) in enumerate([(30000, 804), (30001, 145), (30002, 587), (30003, 135)]):
            with socket.create_connection((ip, port), timeout=3) as s:
                put("xarm", f"report-{port}", bytes([k]) + read_exact(s, 2 * size))
        # Replies to a few requests on the command socket (get_version, get_state, get_servo_angle,
        # get_err_warn_code, get_joint_states).
        with socket.create_connection((ip, 502), timeout=3) as s:
            replies = b""
            for tid, reg in enumerate([0x01, 0x0D, 0x2A, 0x0F, 0x37], start=1):
                s.sendall(struct.pack(">HHHB", tid, 2, 1, reg))
                head = read_exact(s, 6)
                replies += head + read_exact(s, struct.unpack(">H", head[4:6])[0])
            put("xarm", "replies", replies)
    finally:
        p.terminate()
        p.wait()


# --- Pedal: struct input_event (64-bit Linux: 2 longs, u16 type, u16 code, i32 value) ------------
def pedal():
    def ev(us, kind, code, value):
        return struct.pack("=qqHHi", us // 1_000_000, us % 1_000_000, kind, code, value)

    def press(us, code):
        return ev(us, 4, 4, 0x70000 + code) + ev(us, 1, code, 1) + ev(us, 0, 0, 0) + ev(us + 90_000, 1, code, 0) + ev(us + 90_000, 0, 0, 0)

    t = 1_734_000_000_000_000
    KEY_A, KEY_B, KEY_C = 30, 48, 46
    put("pedal", "middle", bytes([24]) + press(t, KEY_B))
    put("pedal", "session", bytes([7]) + press(t, KEY_B) + press(t + 5_000_000, KEY_C) + press(t + 5_100_000, KEY_C) + press(t + 9_000_000, KEY_A))
    put("pedal", "autorepeat", bytes([48]) + ev(t, 1, KEY_B, 1) + ev(t + 250_000, 1, KEY_B, 2) + ev(t + 280_000, 1, KEY_B, 2) + ev(t + 300_000, 1, KEY_B, 0))


# --- URDF, config, replay ----------------------------------------------------------------------------
def files(binary):
    put("urdf", "tilt6.urdf", open(os.path.join(ROOT, "assets/urdf/tilt6.urdf"), "rb").read())
    put("urdf", "xarm7.urdf", subprocess.check_output([binary, "model", "urdf", "--robot", "xarm7"]))
    put("config", "sim.toml", open(os.path.join(ROOT, "config/sim.toml"), "rb").read())
    put("config", "qref.toml", open(os.path.join(ROOT, "config/qref-xarm7-bimanual.toml"), "rb").read())
    put("config", "cameras.toml", """
[[cameras]]
name = "wrist_left"
device = "/dev/v4l/by-id/usb-cam-video-index0"
width = 640
height = 480
fps = 30
format = "mjpeg"
exposure = "auto"

[[cameras]]
name = "scene"
mount = "world"
position = [1.45, 0.0, 0.8]
look_at = [0.35, 0.0, 0.08]
fov_deg = 55.0

[video]
codec = "h264"

[pedal]
path = "/dev/input/by-id/usb-PCsensor_FootSwitch-event-kbd"
toggle = ["KEY_B"]
discard = ["KEY_A"]
next = ["KEY_C", "KEY_PAGEDOWN"]
debounce_ms = 250
grab = true

[vr]
transport = "http"
port = 8080
token_ttl_s = 600
allowed_origins = ["https://proxy.example:9443"]

[cell]
left_base_xyz = [0.0, 0.3, 0.0]
left_base_yaw_deg = 0.0
right_base_xyz = [0.0, -0.3, 0.0]
right_base_yaw_deg = 0.0
""")
    lines = [
        {"t": 0.0, "left": {"position": [0, 1, 0], "quaternion_wxyz": [1, 0, 0, 0], "gripper": 0.5, "engaged": True},
         "right": {"position": [0.2, 1, 0], "quaternion_wxyz": [1, 0, 0, 0], "engaged": False}},
        {"t": 0.01, "left": {"position": [0, 1, 0.01], "quaternion_wxyz": [1, 0, 0, 0], "joints": [0, 0, 0, 0, 0, 0, 0], "engaged": True}},
        {"t": 0.02, "left": {"position": [0, 1, 0.02], "quaternion_wxyz": [1, 0, 0, 0], "tracked": False}, "buttons": {"record_toggle": True}},
    ]
    put("replay", "documented.jsonl", "\n".join(json.dumps(l) for l in lines) + "\nnot json\n{\"t\": \"x\"}\n")


def raw_log(binary):
    d = tempfile.mkdtemp()
    try:
        subprocess.check_call([binary, "sim", "--duration", "0.004", "--record", os.path.join(d, "ds"), "--cameras", "none"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        raw = os.path.join(d, "ds", "raw")
        for n in sorted(os.listdir(raw)):
            if n.endswith(".mcap"):
                data = open(os.path.join(raw, n), "rb").read()
                put("mcap", "sim.mcap", data)
                put("mcap", "cut.mcap", data[: len(data) * 2 // 3])
                break
    finally:
        shutil.rmtree(d)


def scene_log():
    """A small raw log with only the scene channels (`/scene/model`, `/scene/poses`): a real
    session's model is far over the mcap target's input length limit."""
    import io
    from mcap.writer import CompressionType, Writer

    buf = io.BytesIO()
    w = Writer(buf, compression=CompressionType.NONE)
    w.start(profile="", library="seed")
    s1 = w.register_schema(name="unibidex.SceneModel", encoding="jsonschema", data=b"{}")
    s2 = w.register_schema(name="unibidex.ScenePoses", encoding="jsonschema", data=b"{}")
    c1 = w.register_channel(topic="/scene/model", message_encoding="json", schema_id=s1)
    c2 = w.register_channel(topic="/scene/poses", message_encoding="json", schema_id=s2)
    corners = [(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0), (0, 0, 1), (1, 0, 1), (1, 1, 1), (0, 1, 1)]
    cube = {"positions": [x for v in corners for x in v],
            "indices": [0, 1, 2, 0, 2, 3, 4, 5, 6, 4, 6, 7, 0, 1, 5, 0, 5, 4, 2, 3, 7, 2, 7, 6],
            "color": [200, 100, 50], "closed": True}
    model = {"labels": ["table", "object 0 red_cube"], "bodies": [cube, dict(cube, color=[255, 0, 0])],
             "statics": [cube], "background": [10, 20, 30]}
    w.add_message(channel_id=c1, log_time=0, publish_time=0, data=json.dumps(model).encode(), sequence=1)
    for k in range(3):
        t = k * 33_333_333
        poses = {"tick": k, "stamp_ns": t, "poses": [0.1 * k, 0, 0.7, 0, 0, 0, 1, 0.4, -0.1, 0.75, 0, 0, None, 1]}
        w.add_message(channel_id=c2, log_time=t, publish_time=t, data=json.dumps(poses).encode(), sequence=2 + k)
    w.finish()
    put("mcap", "scene.mcap", buf.getvalue())


def jpegs():
    d = tempfile.mkdtemp()
    try:
        for name, args in [
            ("420.jpg", ["-pix_fmt", "yuvj420p"]),
            ("422.jpg", ["-pix_fmt", "yuvj422p"]),
            ("444.jpg", ["-pix_fmt", "yuvj444p"]),
            ("grey.jpg", ["-pix_fmt", "gray"]),
        ]:
            out = os.path.join(d, name)
            subprocess.check_call(["ffmpeg", "-loglevel", "error", "-y", "-f", "lavfi", "-i", "testsrc=size=32x24:rate=1", "-frames:v", "1", *args, "-q:v", "5", out])
            put("jpeg", name, open(out, "rb").read())
    finally:
        shutil.rmtree(d)


if __name__ == "__main__":
    binary = sys.argv[1] if len(sys.argv) > 1 else os.path.join(ROOT, "target/release/unibidex")
    webxr()
    dynamixel()
    xarm(binary)
    pedal()
    files(binary)
    raw_log(binary)
    scene_log()
    jpegs()
