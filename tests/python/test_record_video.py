"""The camera videos of a `unibidex sim --record` dataset, read back with PyAV (the FFmpeg
bindings LeRobot's `pyav` video backend uses) and checked against the LeRobot v3.0 rules and
against the simulation itself.

One scripted session (`--seed 0 --duration 8`, two episodes) is recorded with the three default
simulated cameras. The checks: the video features of meta/info.json and the per-episode video
columns of meta/episodes; every mp4 frame's timestamp and keyframe spacing; LeRobot-style
seek-by-time decoding of every row; the pixels of sampled rows against an independent reference
(`unibidex camera render` re-runs the deterministic session and renders the tick each row holds
at its instant, taken from the raw MCAP log); the per-row camera columns against the MCAP camera
channels; appending a second session to the same dataset; `--cameras none|scene`; and what
happens without ffmpeg on PATH.
"""

import hashlib
import io
import json
import os
import shutil
import subprocess
import base64
from fractions import Fraction
from pathlib import Path

import av
import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest
from mcap.reader import make_reader
from PIL import Image

from test_record_lerobot import check_lerobot_v3, cli  # noqa: F401  (cli is a fixture)

FPS = 30
PERIOD_NS = 4_000_000
CAMERAS = ["scene", "wrist_left", "wrist_right"]
MOVING = ["wrist_left", "wrist_right"]
WIDTH, HEIGHT = 640, 480
PSNR_MIN = 30.0
SESSION = ["--seed", "0", "--duration", "8"]
APPENDED = ["--seed", "1", "--duration", "4"]


def key(cam):
    return f"observation.images.{cam}"


def run(cli, *args, env=None, check=True, timeout=600):
    out = subprocess.run([str(cli), *map(str, args)], capture_output=True, text=True, timeout=timeout, env=env)
    if check:
        assert out.returncode == 0, out.stderr
    return out


def record(cli, root, session, *extra):
    """Runs `sim --record` and returns the raw log it wrote (the one new session-*.mcap)."""
    before = set((root / "raw").glob("session-*.mcap")) if (root / "raw").exists() else set()
    run(cli, "sim", "--record", root, *session, *extra)
    new = set((root / "raw").glob("session-*.mcap")) - before
    assert len(new) == 1, new
    return new.pop()


# ---------------------------------------------------------------------------------------------
# Raw log
# ---------------------------------------------------------------------------------------------


class RawLog:
    """What the checks need of one session's MCAP: the episodes' first-cycle stamps and the
    camera frames by sequence number."""

    def __init__(self, path: Path):
        self.path = path
        events, cycles, self.frames = [], [], {c: {} for c in CAMERAS}
        self.stamp_source = set()
        first_cycle_after = []  # per start event: the first /control/cycle that follows it
        pending = []
        with open(path, "rb") as f:
            # File order: the recorder writes an episode's `start` before the tick it starts at.
            for schema, channel, m in make_reader(f).iter_messages(log_time_order=False):
                t = channel.topic
                if t == "/recorder/episode":
                    e = json.loads(m.data)
                    events.append(e)
                    if e["event"] == "start":
                        pending.append(len(first_cycle_after))
                        first_cycle_after.append(None)
                elif t == "/control/cycle":
                    c = json.loads(m.data)
                    assert m.log_time == c["stamp_ns"]
                    cycles.append(c)
                    for i in pending:
                        first_cycle_after[i] = c
                    pending = []
                elif t.startswith("/camera/"):
                    cam = t[len("/camera/"):]
                    assert schema.name == "foxglove.CompressedImage" and channel.message_encoding == "json"
                    msg = json.loads(m.data)
                    assert msg["seq"] not in self.frames[cam], (cam, msg["seq"])
                    self.frames[cam][msg["seq"]] = (m.log_time, msg)
                    self.stamp_source.add(msg["stamp_source"])
        self.events = events
        self.cycles = cycles
        # Saved episodes: a start followed by a stop (not a discard).
        self.t0 = []
        starts = iter(first_cycle_after)
        for a, b in zip(events, events[1:] + [None]):
            if a["event"] == "start":
                c = next(starts)
                if b is not None and b["event"] == "stop":
                    self.t0.append(c["stamp_ns"])
        # The simulated clock in these offline runs: tick x 4 ms exactly.
        assert all(c["stamp_ns"] == c["tick"] * PERIOD_NS for c in cycles)

    def row_instant(self, episode, k):
        """Instant (ns) of row k of the session's `episode`-th saved episode."""
        return self.t0[episode] + k * 1_000_000_000 // FPS


# ---------------------------------------------------------------------------------------------
# Video
# ---------------------------------------------------------------------------------------------


def psnr(a, b):
    mse = np.mean((a.astype(np.float64) - b.astype(np.float64)) ** 2)
    return float("inf") if mse == 0 else 10 * np.log10(255.0**2 / mse)


def digest(rgb):
    return hashlib.sha1(np.ascontiguousarray(rgb).tobytes()).hexdigest()


def scan_video(path: Path, keep=()):
    """Decodes every frame in order: returns (stream facts, [(pts seconds, keyframe, sha1)],
    {index: rgb for index in keep}, per-channel mean of all frames in [0, 1])."""
    out, kept, sums = [], {}, np.zeros(3)
    with av.open(str(path)) as c:
        s = c.streams.video[0]
        facts = {"codec": s.codec_context.name, "pix_fmt": s.codec_context.pix_fmt, "width": s.width,
                 "height": s.height, "time_base": s.time_base, "audio": len(c.streams.audio)}
        for i, fr in enumerate(c.decode(s)):
            rgb = fr.to_ndarray(format="rgb24")
            out.append((Fraction(fr.pts) * fr.time_base, fr.key_frame, digest(rgb)))
            sums += rgb.reshape(-1, 3).mean(0) / 255.0
            if i in keep:
                kept[i] = rgb
    return facts, out, kept, sums / max(1, len(out))


def decode_at(path: Path, timestamps, tolerance=1e-4):
    """LeRobot's pyav-backend way of reading frames: for each query timestamp, seek to the
    keyframe at or before it, decode forward and take the frame whose pts matches within
    `tolerance` s. Returns {timestamp: rgb}."""
    got = {}
    with av.open(str(path)) as c:
        s = c.streams.video[0]
        for ts in timestamps:
            c.seek(int(round(ts / s.time_base)), stream=s, backward=True, any_frame=False)
            for fr in c.decode(s):
                t = float(fr.pts * fr.time_base)
                if abs(t - ts) <= tolerance:
                    got[ts] = fr.to_ndarray(format="rgb24")
                    break
                if t > ts + tolerance:
                    break
    return got


def render(cli, cam, instants, out: Path, session):
    """`unibidex camera render` of one camera at the given instants (one call): {ns: rgb}."""
    instants = sorted(set(int(t) for t in instants))
    run(cli, "camera", "render", "--camera", cam, "--at", ",".join(map(str, instants)), "--out", out, *session)
    refs = {}
    for t in instants:
        img = Image.open(out / f"{cam}-{t}.ppm")
        assert img.format == "PPM" and img.mode == "RGB" and img.size == (WIDTH, HEIGHT)
        refs[t] = np.asarray(img)
    return refs


# ---------------------------------------------------------------------------------------------
# Fixtures
# ---------------------------------------------------------------------------------------------


def load(root: Path):
    info = json.loads((root / "meta/info.json").read_text())
    eps = pd.concat([pd.read_parquet(p) for p in sorted((root / "meta/episodes").glob("*/*.parquet"))],
                    ignore_index=True).sort_values("episode_index").reset_index(drop=True)
    data = pd.concat([pd.read_parquet(p) for p in sorted((root / "data").glob("*/*.parquet"))],
                     ignore_index=True)
    return info, eps, data


class Recorded:
    def __init__(self, root, logs):
        self.root = root
        self.logs = logs  # [(RawLog, first episode index, number of episodes, session args)]
        self.info, self.eps, self.data = load(root)

    def session_of(self, ep):
        for log, first, n, session in self.logs:
            if first <= ep < first + n:
                return log, ep - first, session
        raise KeyError(ep)

    def video_path(self, cam, ep):
        e = self.eps.iloc[ep]
        return self.root / self.info["video_path"].format(
            video_key=key(cam), chunk_index=e[f"videos/{key(cam)}/chunk_index"],
            file_index=e[f"videos/{key(cam)}/file_index"])

    def rows(self, ep):
        e = self.eps.iloc[ep]
        return self.data.iloc[e["dataset_from_index"]:e["dataset_to_index"]]


@pytest.fixture(scope="module")
def base(cli, tmp_path_factory):
    root = tmp_path_factory.mktemp("video") / "ds"
    log = RawLog(record(cli, root, SESSION))
    ds = Recorded(root, [])
    ds.logs = [(log, 0, ds.info["total_episodes"], SESSION)]
    assert len(log.t0) == ds.info["total_episodes"] >= 2
    return ds


# ---------------------------------------------------------------------------------------------
# Checks shared by the first and the appended sessions
# ---------------------------------------------------------------------------------------------


def check_features(info, cams):
    assert info["video_path"] == "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4"
    videos = sorted(k for k, f in info["features"].items() if f["dtype"] == "video")
    assert videos == sorted(key(c) for c in cams)
    for c in cams:
        ft = info["features"][key(c)]
        assert ft["shape"] == [HEIGHT, WIDTH, 3]
        assert ft["names"] == ["height", "width", "channels"]
        assert ft["info"] == {"video.height": HEIGHT, "video.width": WIDTH, "video.codec": "h264",
                              "video.pix_fmt": "yuv420p", "video.fps": FPS, "video.channels": 3,
                              "has_audio": False, "is_depth_map": False}, ft["info"]
        assert info["features"][f"camera.{c}.frame_age"] == {"dtype": "float32", "shape": [1], "names": ["seconds"]}
        assert info["features"][f"camera.{c}.frame"] == {"dtype": "int64", "shape": [2], "names": ["seq", "repeated"]}


def check_episode_video_columns(ds, cams):
    """from/to exact, contiguous within a file, the first episode of a file from 0."""
    for c in cams:
        k = key(c)
        prev = {}
        for _, e in ds.eps.iterrows():
            f = (e[f"videos/{k}/chunk_index"], e[f"videos/{k}/file_index"])
            frm, to = float(e[f"videos/{k}/from_timestamp"]), float(e[f"videos/{k}/to_timestamp"])
            assert abs((to - frm) - e["length"] / FPS) <= 1e-9, (c, e["episode_index"], frm, to)
            if f in prev:
                assert frm == prev[f], (c, e["episode_index"], frm, prev[f])
            else:
                assert frm == 0.0, (c, e["episode_index"], frm)
            prev[f] = to


def check_mp4s(ds, cams, keep_rows=()):
    """Every mp4 with PyAV: frame count, exact pts, codec, keyframe spacing; then seek-by-time
    decoding of every row. Returns ({(cam, global row): rgb} for keep_rows, {cam: [sha1 per
    frame of file 0]}, {cam: per-channel mean})."""
    kept, hashes, means = {}, {}, {}
    for c in cams:
        k = key(c)
        files = {}
        for _, e in ds.eps.iterrows():
            files.setdefault(ds.video_path(c, e["episode_index"]), []).append(e)
        for path, eps in files.items():
            total = int(sum(e["length"] for e in eps))
            # frame index within the file of each kept row
            want = {}
            for e in eps:
                base_frame = round(float(e[f"videos/{k}/from_timestamp"]) * FPS)
                for r in keep_rows:
                    if e["dataset_from_index"] <= r < e["dataset_to_index"]:
                        want[base_frame + r - e["dataset_from_index"]] = r
            facts, frames, rgb, mean = scan_video(path, keep=set(want))
            assert facts["codec"] == "h264" and facts["pix_fmt"] == "yuv420p", facts
            assert (facts["width"], facts["height"]) == (WIDTH, HEIGHT) and facts["audio"] == 0
            assert len(frames) == total, (path, len(frames), total)
            for i, (t, _, _) in enumerate(frames):
                assert abs(float(t) - i / FPS) <= 1e-9, (path, i, float(t))
            for i in range(len(frames)):
                assert frames[i][1] or (i > 0 and frames[i - 1][1]), f"{path}: no keyframe at frame {i - 1} or {i}"
            hashes.setdefault(c, []).append([h for _, _, h in frames])
            means[c] = mean
            for i, r in want.items():
                kept[(c, r)] = rgb[i]
            # Every row, as LeRobot reads it: from_timestamp + frame_index / fps.
            queries = {}
            for e in eps:
                frm = float(e[f"videos/{k}/from_timestamp"])
                for fi in range(int(e["length"])):
                    queries[frm + fi / FPS] = round(frm * FPS) + fi
            got = decode_at(path, list(queries))
            missing = [t for t in queries if t not in got]
            assert not missing, f"{path}: {len(missing)} rows not decodable by time, first at {missing[:3]}"
            for t, i in queries.items():
                assert digest(got[t]) == frames[i][2], f"{path}: seek to {t} s gives another picture than frame {i}"
    return kept, hashes, means


def check_rows_against_log(ds, cams, episodes):
    """Every row has a frame, taken from the MCAP camera channel at row instant - frame_age."""
    for ep in episodes:
        log, local, _ = ds.session_of(ep)
        rows = ds.rows(ep)
        for c in cams:
            frame = np.stack(rows[f"camera.{c}.frame"].values)
            age = rows[f"camera.{c}.frame_age"].values.astype(np.float64)
            assert (frame[:, 0] >= 0).all(), (c, ep)
            assert (frame[:, 1] == 0).all(), f"{c} episode {ep}: repeated frames in an offline run"
            assert (age >= 0).all() and (age < PERIOD_NS / 1e9).all(), (c, ep, age.min(), age.max())
            for k, (seq, a) in enumerate(zip(frame[:, 0], age)):
                assert seq in log.frames[c], f"{c} episode {ep} row {k}: seq {seq} not in {log.path.name}"
                log_time, msg = log.frames[c][seq]
                instant = log.row_instant(local, k)
                assert abs(log_time - (instant - a * 1e9)) <= 1_000, (c, ep, k, log_time, instant, a)
                assert log_time <= instant


def check_log_cameras(log, cams):
    assert sorted(c for c in CAMERAS if log.frames[c]) == sorted(cams)
    for c in cams:
        seqs = sorted(log.frames[c])
        assert seqs == list(range(len(seqs))), f"{c}: gaps in the camera sequence numbers"
        for seq in seqs:
            log_time, msg = log.frames[c][seq]
            assert msg["format"] == "jpeg" and msg["frame_id"] == c
            assert (msg["width"], msg["height"]) == (WIDTH, HEIGHT)
            assert msg["timestamp"]["sec"] * 1_000_000_000 + msg["timestamp"]["nsec"] == log_time
            img = Image.open(io.BytesIO(base64.b64decode(msg["data"])))
            img.load()
            assert img.format == "JPEG" and img.size == (WIDTH, HEIGHT), (c, seq, img.size)


def sample_rows(length, n=8):
    return sorted(set([0, 1] + [int(round(x)) for x in np.linspace(0, length - 1, n)]))


# ---------------------------------------------------------------------------------------------
# Tests
# ---------------------------------------------------------------------------------------------


def test_video_features_and_episode_columns(base):
    info, eps, data = base.info, base.eps, base.data
    check_features(info, CAMERAS)
    # No parquet column for a video feature (LeRobot reads them from the mp4 files).
    for p in sorted((base.root / "data").glob("*/*.parquet")):
        names = pq.read_schema(p).names
        for c in CAMERAS:
            assert key(c) not in names and not any(n.startswith(key(c) + "/") for n in names)
            assert f"camera.{c}.frame" in names and f"camera.{c}.frame_age" in names
    check_episode_video_columns(base, CAMERAS)
    assert info["total_frames"] == len(data) == int(eps["length"].sum())
    # Image stats, (3, 1, 1) as LeRobot's compute_episode_stats writes them, values in [0, 1].
    stats = json.loads((base.root / "meta/stats.json").read_text())
    for c in CAMERAS:
        s = stats[key(c)]
        for q in ["min", "max", "mean", "std", "q01", "q10", "q50", "q90", "q99"]:
            a = np.asarray(s[q], np.float64)
            assert a.shape == (3, 1, 1), (c, q, a.shape)
            assert ((a >= 0) & (a <= 1)).all(), (c, q)
        assert (np.asarray(s["min"]) <= np.asarray(s["mean"])).all()
        assert (np.asarray(s["mean"]) <= np.asarray(s["max"])).all()
        for _, e in eps.iterrows():
            assert np.asarray(list(e[f"stats/{key(c)}/mean"])).size == 3


def test_mp4_frames_timestamps_and_pixels(base, cli, tmp_path):
    """PyAV on every mp4, then the pixels of sampled rows against `unibidex camera render`."""
    samples = {}  # global row -> (episode, local row, shifted local row)
    for _, e in base.eps.iterrows():
        n = int(e["length"])
        for k in sample_rows(n):
            j = k + 10 if k + 10 < n else k - 10
            samples[int(e["dataset_from_index"]) + k] = (int(e["episode_index"]), k, j)
    kept, _, means = check_mp4s(base, CAMERAS, keep_rows=samples)

    # The stats' mean agrees with the decoded frames (LeRobot samples frames; all are used here).
    stats = json.loads((base.root / "meta/stats.json").read_text())
    for c in CAMERAS:
        np.testing.assert_allclose(np.asarray(stats[key(c)]["mean"]).ravel(), means[c], atol=0.02)

    report = {}
    for c in CAMERAS:
        log = base.logs[0][0]
        instants = []
        for r, (ep, k, j) in samples.items():
            instants += [log.row_instant(ep, k), log.row_instant(ep, j)]
        refs = render(cli, c, instants, tmp_path / "ref", SESSION)
        aligned, shifted = [], []
        for r, (ep, k, j) in samples.items():
            img = kept[(c, r)]
            aligned.append(psnr(img, refs[log.row_instant(ep, k)]))
            shifted.append(psnr(img, refs[log.row_instant(ep, j)]))
        aligned, shifted = np.array(aligned), np.array(shifted)
        report[c] = (aligned.min(), aligned.max(), shifted.min(), np.median(shifted),
                     np.mean(shifted < aligned - 6.0))
        bad = [(r, round(p, 1)) for r, p in zip(samples, aligned) if p < PSNR_MIN]
        assert not bad, f"{c}: rows whose video frame is not the rendered tick (row, PSNR dB): {bad}"
        if c in MOVING:
            # The check can fail: a picture 10 rows (1/3 s) away is clearly different for most rows.
            lower = np.mean(shifted < aligned - 6.0)
            assert lower > 0.5, (c, lower, list(zip(samples, aligned.round(1), shifted.round(1))))
            assert shifted.min() < PSNR_MIN
    print(f"{len(samples)} rows; PSNR dB (aligned min/max, 10 rows off min/median, share >= 6 dB lower):",
          {c: tuple(round(float(x), 2) for x in v) for c, v in report.items()})


def test_rows_and_camera_channels_of_the_raw_log(base):
    log = base.logs[0][0]
    assert log.stamp_source == {"sim"}
    check_log_cameras(log, CAMERAS)
    check_rows_against_log(base, CAMERAS, range(base.info["total_episodes"]))
    # Each camera sequence number is used once per row here (no repeats, no drops): the rows of
    # all episodes cover the frames the camera produced while recording.
    for c in CAMERAS:
        seqs = np.stack(base.data[f"camera.{c}.frame"].values)[:, 0]
        assert (np.diff(seqs) > 0).all()


def test_a_second_session_appends_to_the_videos(base, cli, tmp_path):
    root = tmp_path / "ds"
    shutil.copytree(base.root, root)
    n0 = base.info["total_episodes"]
    log2 = RawLog(record(cli, root, APPENDED))
    ds = Recorded(root, [])
    n2 = ds.info["total_episodes"] - n0
    assert n2 == len(log2.t0) >= 1
    ds.logs = [(base.logs[0][0], 0, n0, SESSION), (log2, n0, n2, APPENDED)]
    check_features(ds.info, CAMERAS)
    check_episode_video_columns(ds, CAMERAS)
    for c in CAMERAS:
        k = key(c)
        first_new = ds.eps.iloc[n0]
        last_old = ds.eps.iloc[n0 - 1]
        if (first_new[f"videos/{k}/chunk_index"], first_new[f"videos/{k}/file_index"]) == (
                last_old[f"videos/{k}/chunk_index"], last_old[f"videos/{k}/file_index"]):
            assert first_new[f"videos/{k}/from_timestamp"] == last_old[f"videos/{k}/to_timestamp"]
        else:
            assert first_new[f"videos/{k}/from_timestamp"] == 0.0
    # The first session's episodes are unchanged.
    pd.testing.assert_frame_equal(ds.data.iloc[:len(base.data)].reset_index(drop=True), base.data)

    samples = {}
    for ep in range(n0, n0 + n2):
        e = ds.eps.iloc[ep]
        for k in sample_rows(int(e["length"]), n=3):
            samples[int(e["dataset_from_index"]) + k] = (ep - n0, k)
    kept, hashes, _ = check_mp4s(ds, CAMERAS, keep_rows=samples)
    for c in CAMERAS:
        # Stream copy: the first session's frames decode to the same pictures as before.
        _, old, _, _ = scan_video(base.video_path(c, 0))
        assert hashes[c][0][:len(old)] == [h for _, _, h in old], c
    check_rows_against_log(ds, CAMERAS, range(n0, n0 + n2))
    check_log_cameras(log2, CAMERAS)
    lows = []
    for c in CAMERAS:
        refs = render(cli, c, [log2.row_instant(ep, k) for ep, k in samples.values()], tmp_path / "ref", APPENDED)
        for r, (ep, k) in samples.items():
            p = psnr(kept[(c, r)], refs[log2.row_instant(ep, k)])
            lows.append(p)
            assert p >= PSNR_MIN, (c, r, p)
    print(f"appended: {n2} episodes, PSNR {min(lows):.1f}..{max(lows):.1f} dB")


def test_cameras_none_and_a_single_camera(cli, tmp_path):
    none = tmp_path / "none"
    record(cli, none, ["--seed", "0", "--duration", "2"], "--cameras", "none")
    info, eps, data = check_lerobot_v3(none)
    assert not [k for k, f in info["features"].items() if f["dtype"] in ("video", "image")]
    assert info["video_path"] is None  # as LeRobot writes it for a dataset without videos
    assert not [k for k in info["features"] if k.startswith("camera.")]
    assert not any(c.startswith("videos/") for c in eps.columns)
    assert not (none / "videos").exists()
    log = RawLog(next((none / "raw").glob("*.mcap")))
    assert not any(log.frames.values())

    one = tmp_path / "scene"
    log = RawLog(record(cli, one, ["--seed", "0", "--duration", "2"], "--cameras", "scene"))
    ds = Recorded(one, [])
    ds.logs = [(log, 0, ds.info["total_episodes"], None)]
    check_features(ds.info, ["scene"])
    assert not [k for k in ds.info["features"] if k.startswith(("camera.wrist", "observation.images.wrist"))]
    assert sorted(p.name for p in (one / "videos").iterdir()) == [key("scene")]
    check_episode_video_columns(ds, ["scene"])
    check_mp4s(ds, ["scene"])
    check_log_cameras(log, ["scene"])
    check_rows_against_log(ds, ["scene"], range(ds.info["total_episodes"]))


def test_without_ffmpeg_recording_fails_before_it_starts(cli, tmp_path):
    empty = tmp_path / "bin"
    empty.mkdir()
    env = {k: v for k, v in os.environ.items() if k != "PATH"}
    env["PATH"] = str(empty)
    assert shutil.which("ffmpeg", path=env["PATH"]) is None
    for root, existed in [(tmp_path / "new", False), (tmp_path / "empty", True)]:
        if existed:
            root.mkdir()
        out = run(cli, "sim", "--record", root, "--seed", "0", "--duration", "2", env=env, check=False)
        assert out.returncode != 0
        lines = out.stderr.strip().splitlines()
        assert len(lines) == 1, out.stderr
        assert "ffmpeg" in lines[0] and "package" in lines[0] and "--cameras none" in lines[0], lines[0]
        assert out.stdout.strip() == "", out.stdout
        # Nothing is left behind: no directory if there was none, an empty one if it existed.
        if existed:
            assert list(root.iterdir()) == []
        else:
            assert not root.exists() or list(root.iterdir()) == []
    # Without video, no ffmpeg is needed.
    run(cli, "sim", "--record", tmp_path / "nocam", "--seed", "0", "--duration", "1", "--cameras", "none", env=env)
