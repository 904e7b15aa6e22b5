"""Read back a unibidex recording with the tools dataset users use.

The dataset is written by the real recorder (through the `synth` example of unibidex-record, a
synthetic 250 Hz control loop) and checked with pyarrow, pandas and Hugging Face `datasets` (the
library LeRobot loads parquet through) against the LeRobot v3.0 rules: the `meta/` files, frame
counts, episode boundaries, feature shapes, timestamps on the frame grid and the statistics.
The raw log is read with the `mcap` package and the dataset's frames are checked against it.
"""

import json
import math
import os
import signal
import subprocess
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from mcap.reader import make_reader, NonSeekingReader

REPO = Path(__file__).resolve().parents[2]
FPS = 30
PERIOD_NS = 4_000_000


def _bin(env, default):
    p = Path(os.environ.get(env, REPO / default))
    return p if p.is_absolute() else REPO / p


@pytest.fixture(scope="session")
def synth():
    exe = _bin("UNIBIDEX_RECORD_SYNTH", "target/debug/examples/synth")
    if not exe.exists():
        subprocess.run(["cargo", "build", "-p", "unibidex-record", "--example", "synth"], cwd=REPO, check=True)
    return exe


@pytest.fixture(scope="session")
def cli():
    exe = _bin("UNIBIDEX_BIN", "target/debug/unibidex")
    if not exe.exists():
        subprocess.run(["cargo", "build", "-p", "unibidex-cli"], cwd=REPO, check=True)
    return exe


def run_synth(synth, root, *args, check=True):
    out = subprocess.run([str(synth), str(root), *map(str, args)], capture_output=True, text=True, timeout=300)
    if check:
        assert out.returncode == 0, out.stderr
    return out


# ---------------------------------------------------------------------------------------------
# LeRobot v3.0 rules (as LeRobotDatasetMetadata / LeRobotDataset apply them)
# ---------------------------------------------------------------------------------------------

DEFAULT_FEATURES = {"timestamp": "float32", "frame_index": "int64", "episode_index": "int64",
                    "index": "int64", "task_index": "int64"}
EPISODE_COLUMNS = ["episode_index", "tasks", "length", "data/chunk_index", "data/file_index",
                   "dataset_from_index", "dataset_to_index", "meta/episodes/chunk_index",
                   "meta/episodes/file_index"]


def arrow_type_ok(field_type, ft):
    dtype = {"float32": pa.float32(), "int64": pa.int64()}[ft["dtype"]]
    shape = ft["shape"]
    if list(shape) == [1]:
        return field_type == dtype
    return (pa.types.is_fixed_size_list(field_type) and field_type.list_size == shape[0]
            and field_type.value_type == dtype)


def check_lerobot_v3(root: Path):
    """Applies the v3.0 rules; returns (info, episodes DataFrame, data DataFrame)."""
    info = json.loads((root / "meta/info.json").read_text())
    assert info["codebase_version"] == "v3.0"
    for key in ["robot_type", "total_episodes", "total_frames", "total_tasks", "chunks_size",
                "data_files_size_in_mb", "fps", "splits", "data_path", "features"]:
        assert key in info, key
    assert info["data_path"] == "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
    fps = info["fps"]
    features = info["features"]
    for name, dt in DEFAULT_FEATURES.items():
        assert features[name] == {"dtype": dt, "shape": [1], "names": None}, name
    for name, ft in features.items():
        assert "/" not in name
        assert isinstance(ft["shape"], list) and len(ft["shape"]) == 1
        if ft["names"] is not None:
            assert len(ft["names"]) == ft["shape"][0], name

    # Tasks: a DataFrame indexed by the task string, as LeRobot reads it back.
    tasks = pd.read_parquet(root / "meta/tasks.parquet")
    assert tasks.index.name == "task"
    assert list(tasks["task_index"]) == list(range(len(tasks)))
    assert info["total_tasks"] == len(tasks)

    # Episodes metadata: every meta/episodes/*/*.parquet, contiguous.
    ep_files = sorted((root / "meta/episodes").glob("*/*.parquet"))
    assert ep_files
    eps = pd.concat([pd.read_parquet(p) for p in ep_files], ignore_index=True)
    for c in EPISODE_COLUMNS:
        assert c in eps.columns, c
    eps = eps.sort_values("episode_index").reset_index(drop=True)
    assert list(eps["episode_index"]) == list(range(info["total_episodes"]))
    assert int(eps["length"].sum()) == info["total_frames"]
    assert eps["dataset_from_index"].iloc[0] == 0
    assert (eps["dataset_to_index"] - eps["dataset_from_index"] == eps["length"]).all()
    assert (eps["dataset_from_index"].iloc[1:].values == eps["dataset_to_index"].iloc[:-1].values).all()
    assert info["splits"] == {"train": f"0:{info['total_episodes']}"}
    for _, e in eps.iterrows():
        for t in e["tasks"]:
            assert t in tasks.index
        p = root / f"meta/episodes/chunk-{e['meta/episodes/chunk_index']:03d}/file-{e['meta/episodes/file_index']:03d}.parquet"
        assert p.exists()

    # Data: the files LeRobot globs, concatenated in order.
    data_files = sorted((root / "data").glob("*/*.parquet"))
    tables = [pq.read_table(p) for p in data_files]
    for t in tables:
        for name, ft in features.items():
            if ft["dtype"] in ("video", "image"):
                continue
            assert arrow_type_ok(t.schema.field(name).type, ft), (name, t.schema.field(name).type)
    data = pa.concat_tables(tables).to_pandas()
    assert len(data) == info["total_frames"]
    assert (data["index"].values == np.arange(len(data))).all()
    for _, e in eps.iterrows():
        path = root / info["data_path"].format(chunk_index=e["data/chunk_index"], file_index=e["data/file_index"])
        assert path.exists()
        rows = data.iloc[e["dataset_from_index"]:e["dataset_to_index"]]
        assert (rows["episode_index"] == e["episode_index"]).all()
        assert list(rows["frame_index"]) == list(range(e["length"]))
        assert (rows["task_index"] == tasks.loc[e["tasks"][0], "task_index"]).all()
        ts = rows["timestamp"].values.astype(np.float64)
        # LeRobot's check_timestamps_sync: consecutive frames 1/fps apart within 1e-4 s.
        assert abs(ts[0]) < 1e-6
        assert np.all(np.abs(np.diff(ts) - 1.0 / fps) <= 1e-4)
        with pq.ParquetFile(path) as f:
            assert f.metadata.num_rows >= e["length"]

    # Stats: recomputed from the data, globally and per episode.
    stats = json.loads((root / "meta/stats.json").read_text())
    for name, ft in features.items():
        arr = np.stack(data[name].values).astype(np.float64).reshape(len(data), -1)
        s = stats[name]
        assert s["count"] == [len(data)], name
        np.testing.assert_allclose(s["min"], arr.min(0), rtol=1e-6, atol=1e-9, err_msg=name)
        np.testing.assert_allclose(s["max"], arr.max(0), rtol=1e-6, atol=1e-9, err_msg=name)
        np.testing.assert_allclose(s["mean"], arr.mean(0), rtol=1e-6, atol=1e-7, err_msg=name)
        np.testing.assert_allclose(s["std"], arr.std(0), rtol=1e-5, atol=1e-7, err_msg=name)
        assert len(s["mean"]) == ft["shape"][0]
        for _, e in eps.iterrows():
            part = arr[e["dataset_from_index"]:e["dataset_to_index"]]
            assert list(e[f"stats/{name}/count"]) == [e["length"]]
            np.testing.assert_allclose(list(e[f"stats/{name}/mean"]), part.mean(0), rtol=1e-6, atol=1e-7)
            np.testing.assert_allclose(list(e[f"stats/{name}/max"]), part.max(0), rtol=1e-6, atol=1e-9)
        check_quantiles(name, s, arr, eps)
    return info, eps, data


QUANTILES = {"q01": 0.01, "q10": 0.10, "q50": 0.50, "q90": 0.90, "q99": 0.99}


def check_quantiles(name, s, arr, eps):
    """LeRobot v3 quantile stats: exact per episode (numpy's default method); dataset-wide an
    estimate from the episodes' summaries, checked against numpy on all frames: exact for one
    episode, within the per-episode envelope, and a small rank error."""
    per = {q: [] for q in QUANTILES}
    for _, e in eps.iterrows():
        part = arr[e["dataset_from_index"]:e["dataset_to_index"]]
        for q, p in QUANTILES.items():
            got = np.asarray(list(e[f"stats/{name}/{q}"]), np.float64)
            assert got.shape == (arr.shape[1],), (name, q)
            np.testing.assert_allclose(got, np.quantile(part, p, axis=0), rtol=1e-9, atol=1e-12,
                                       err_msg=f"episode {e['episode_index']} {name} {q}")
            per[q].append(got)
    for q, p in QUANTILES.items():
        est = np.asarray(s[q], np.float64)
        assert est.shape == (arr.shape[1],), (name, q)
        if len(eps) == 1:
            np.testing.assert_allclose(est, np.quantile(arr, p, axis=0), rtol=1e-9, atol=1e-12)
            continue
        lo, hi = np.min(per[q], axis=0), np.max(per[q], axis=0)
        assert np.all(est >= lo - 1e-9) and np.all(est <= hi + 1e-9), (name, q)
        # Rank error: est is a p-quantile of all frames to within 8 % of the frames (the
        # piecewise-linear model of each episode is weakest for sine-like and 0/1 signals:
        # 0.07 at worst here, where LeRobot's min/max envelope is off by up to 0.37).
        below = (arr < est).mean(0)
        at_or_below = (arr <= est).mean(0)
        assert np.all(below <= p + 0.08) and np.all(at_or_below >= p - 0.08), (name, q, below, at_or_below)


def load_with_hf_datasets(root: Path, info):
    """Loads the data files the way LeRobot does: `datasets.Dataset.from_parquet` with the
    features of info.json (Sequence(length=n) for vectors, Value for shape [1])."""
    os.environ.setdefault("HF_DATASETS_OFFLINE", "1")
    import datasets

    hf = {}
    for k, ft in info["features"].items():
        if ft["shape"] == [1]:
            hf[k] = datasets.Value(ft["dtype"])
        else:
            hf[k] = datasets.Sequence(length=ft["shape"][0], feature=datasets.Value(ft["dtype"]))
    parts = [datasets.Dataset.from_parquet(str(p), features=datasets.Features(hf),
                                           cache_dir=str(root.parent / "hf-cache"))
             for p in sorted((root / "data").glob("*/*.parquet"))]
    return datasets.concatenate_datasets(parts)


def mcap_messages(path: Path, truncated=False):
    with open(path, "rb") as f:
        reader = NonSeekingReader(f) if truncated else make_reader(f)
        kw = {"log_time_order": False} if truncated else {}
        out = []
        try:
            for schema, channel, message in reader.iter_messages(**kw):
                out.append((schema, channel, message))
        except Exception:
            if not truncated:
                raise
        return out


def check_foxglove_readable(topics):
    """What Foxglove needs of an MCAP file with JSON messages: `json` message encoding, a
    `jsonschema` schema that is a valid JSON Schema the messages conform to, and for its 3D panel
    the well-known `foxglove.FrameTransforms` schema on `/tf`."""
    import jsonschema

    for topic, msgs in topics.items():
        schema, channel, _ = msgs[0]
        assert channel.message_encoding == "json" and schema.encoding == "jsonschema", topic
        js = json.loads(schema.data)
        jsonschema.Draft7Validator.check_schema(js)
        validator = jsonschema.Draft7Validator(js)
        for _, _, m in msgs[:: max(1, len(msgs) // 50)]:
            validator.validate(json.loads(m.data))
    tf = topics["/tf"]
    assert tf[0][0].name == "foxglove.FrameTransforms"
    # At most 50 Hz of log time, stamped as logged, the tool pose as in /control/cycle.
    times = [m.log_time for _, _, m in tf]
    assert all(b - a >= 20_000_000 for a, b in zip(times, times[1:]))
    cycles = {m.log_time: json.loads(m.data) for _, _, m in topics["/control/cycle"]}
    assert len(tf) >= len(cycles) * 4_000_000 // 20_000_000 - 1
    for _, _, m in tf[:: max(1, len(tf) // 20)]:
        msg = json.loads(m.data)
        frames = [(t["parent_frame_id"], t["child_frame_id"]) for t in msg["transforms"]]
        assert frames == [("left_base", "left_tool"), ("left_base", "left_target"),
                          ("right_base", "right_tool"), ("right_base", "right_target")]
        t0 = msg["transforms"][0]
        assert t0["timestamp"]["sec"] * 1_000_000_000 + t0["timestamp"]["nsec"] == m.log_time
        tool = cycles[m.log_time]["left"]["tool"]
        assert t0["translation"] == tool["position"] and t0["rotation"] == tool["orientation"]


# ---------------------------------------------------------------------------------------------


def test_dataset_and_raw_log_read_back(synth, cli, tmp_path):
    root = tmp_path / "ds"
    status = json.loads(run_synth(synth, root, "--episodes", 4, "--seconds", 2.5, "--discard").stdout)
    assert status["episodes_saved"] == 4 and status["episodes_discarded"] == 4
    assert status["dropped"] == 0 and status["error"] is None
    assert status["max_save_ms"] < 1000

    info, eps, data = check_lerobot_v3(root)
    n = 625  # records per episode (2.5 s at 250 Hz)
    frames = (n - 1) * PERIOD_NS * FPS // 1_000_000_000 + 1
    assert info["total_episodes"] == 4 and info["fps"] == FPS
    assert list(eps["length"]) == [frames] * 4
    assert list(eps["tasks"].map(list)) == [["hand over the cup"], ["fold the towel"]] * 2
    assert info["features"]["observation.state"]["shape"] == [16]
    assert info["features"]["action"]["shape"] == [16]
    assert info["features"]["observation.tau_ext"]["shape"] == [14]
    assert info["features"]["observation.ee_pose"]["shape"] == [14]
    assert len(data["observation.state"].iloc[0]) == 16

    hf = load_with_hf_datasets(root, info)
    assert len(hf) == info["total_frames"]
    row = hf[frames + 3]
    assert len(row["observation.state"]) == 16 and row["episode_index"] == 1 and row["frame_index"] == 3

    # Raw log: every stream at full rate, JSON with JSON Schemas.
    logs = list((root / "raw").glob("*.mcap"))
    assert len(logs) == 1
    msgs = mcap_messages(logs[0])
    topics = {}
    for schema, channel, m in msgs:
        topics.setdefault(channel.topic, []).append((schema, channel, m))
        assert channel.message_encoding == "json" and schema.encoding == "jsonschema"
    ticks = 25 + 4 * (100 + n + 50)
    assert len(topics["/control/cycle"]) == ticks
    assert len(topics["/follower/state"]) == ticks
    assert len(topics["/follower/command"]) == ticks
    assert len(topics["/haptic"]) == ticks
    assert len(topics["/input/sample"]) == math.ceil(ticks / 2)
    log_times = [m.log_time for _, _, m in topics["/control/cycle"]]
    assert all(b - a == PERIOD_NS for a, b in zip(log_times, log_times[1:]))
    json.loads(topics["/control/cycle"][0][0].data)  # the schema is JSON
    check_foxglove_readable(topics)
    events = [json.loads(m.data) for _, _, m in topics["/recorder/episode"]]
    assert [e["event"] for e in events] == ["start", "discard", "start", "stop"] * 4

    # Frames follow the resampling rule against the raw log: frame k of an episode is the newest
    # record at or before start + k/fps.
    follower = {json.loads(m.data)["tick"]: json.loads(m.data) for _, _, m in topics["/follower/state"]}
    starts = [e["tick"] + 1 for e in events if e["event"] == "start"][1::2]
    for ep, start in enumerate(starts):
        for k in (0, 1, 17, frames - 1):
            tick = start + (k * 1_000_000_000 // FPS) // PERIOD_NS
            rec = follower[tick]
            got = data["observation.state"].iloc[ep * frames + k]
            want = rec["left"]["q"] + [rec["left"]["gripper"]] + rec["right"]["q"] + [rec["right"]["gripper"]]
            np.testing.assert_array_equal(np.asarray(got, np.float32), np.asarray(want, np.float32))

    # `unibidex dataset info` agrees.
    out = subprocess.run([str(cli), "dataset", "info", str(root), "--json"], capture_output=True, text=True, check=True)
    summary = json.loads(out.stdout)
    assert summary["total_episodes"] == 4 and summary["total_frames"] == info["total_frames"]

    # `unibidex dataset export` of the raw log gives the same data.
    exported = tmp_path / "exported"
    subprocess.run([str(cli), "dataset", "export", str(logs[0]), str(exported)], check=True, capture_output=True)
    _, eps2, data2 = check_lerobot_v3(exported)
    assert list(eps2["length"]) == list(eps["length"])
    for col in ["observation.state", "action", "observation.tau_ext", "control.qref_index"]:
        np.testing.assert_array_equal(np.stack(data2[col].values), np.stack(data[col].values))


def test_kill_9_during_an_episode_keeps_every_earlier_episode(synth, cli, tmp_path):
    root = tmp_path / "ds"
    p = subprocess.Popen([str(synth), str(root), "--episodes", "2", "--seconds", "1.0", "--hang"],
                         stdout=subprocess.PIPE, text=True)
    line = p.stdout.readline()
    assert "hanging" in line
    time.sleep(1.5)  # well inside the unfinished third episode
    p.send_signal(signal.SIGKILL)
    p.wait(timeout=10)

    info, eps, _ = check_lerobot_v3(root)
    assert info["total_episodes"] == 2
    out = subprocess.run([str(cli), "dataset", "repair", str(root)], capture_output=True, text=True, check=True)
    assert "2 episodes" in out.stdout and "0 episodes and 0 rows dropped" in out.stdout
    log = next((root / "raw").glob("*.mcap"))
    msgs = mcap_messages(log, truncated=True)
    events = [json.loads(m.data)["event"] for _, c, m in msgs if c.topic == "/recorder/episode"]
    assert events[:4] == ["start", "stop", "start", "stop"]

    # The interrupted episode can be recovered from the raw log (up to its last flushed chunk).
    rec = tmp_path / "recovered"
    out = subprocess.run([str(cli), "dataset", "export", "--keep-partial", str(log), str(rec)],
                         capture_output=True, text=True, check=True)
    assert "cut short" in out.stdout
    info2, eps2, _ = check_lerobot_v3(rec)
    assert info2["total_episodes"] in (2, 3)
    assert list(eps2["length"][:2]) == list(eps["length"])

    # Appending to the crashed dataset works: a new session adds new files.
    run_synth(synth, root, "--episodes", 1, "--seconds", 0.5)
    info3, eps3, _ = check_lerobot_v3(root)
    assert info3["total_episodes"] == 3
    assert eps3["data/file_index"].iloc[2] != eps3["data/file_index"].iloc[0]


def test_full_disk_stops_recording_and_keeps_saved_episodes(synth, tmp_path):
    root = tmp_path / "ds"
    out = run_synth(synth, root, "--episodes", 30, "--seconds", 1.0, "--budget", 3_000_000, check=False)
    assert out.returncode == 3
    assert "no space left" in out.stdout or "disk full" in out.stderr
    info, eps, _ = check_lerobot_v3(root)
    assert 1 <= info["total_episodes"] < 30


def test_other_feature_sets_and_versions_are_refused(synth, tmp_path):
    root = tmp_path / "ds"
    run_synth(synth, root, "--episodes", 1, "--seconds", 0.5)
    out = run_synth(synth, root, "--episodes", 1, "--fps", 15, check=False)
    assert out.returncode != 0 and "fps" in out.stderr
    info = json.loads((root / "meta/info.json").read_text())
    info["codebase_version"] = "v2.1"
    (root / "meta/info.json").write_text(json.dumps(info))
    out = run_synth(synth, root, "--episodes", 1, check=False)
    assert out.returncode != 0 and "v2.1" in out.stderr


def test_a_real_full_tmpfs_stops_recording_and_keeps_saved_episodes(synth, tmp_path):
    mnt = tmp_path / "tiny"
    mnt.mkdir()
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=3m", "tmpfs", str(mnt)], capture_output=True)
    if r.returncode != 0:
        pytest.skip("cannot mount a tmpfs here (needs root)")
    try:
        out = run_synth(synth, mnt / "ds", "--episodes", 40, "--seconds", 1.0, check=False)
        assert out.returncode == 3, out.stdout + out.stderr
        assert "no space left" in out.stdout.lower()
        info, eps, _ = check_lerobot_v3(mnt / "ds")
        assert 1 <= info["total_episodes"] < 40
        leftovers = [p for p in (mnt / "ds").rglob("*") if p.name.endswith((".tmp", ".bak"))]
        assert leftovers == []
    finally:
        subprocess.run(["umount", str(mnt)], check=False)
