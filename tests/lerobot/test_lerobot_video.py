"""A `unibidex sim --record` dataset with cameras, read by the real LeRobot library (0.7.1).

Two scripted sessions are recorded into one directory (the second appends episodes and continues
the video files). `LeRobotDataset` opens it with the `pyav` and the `torchcodec` video backends,
every row is read (`ds[i]` for all i) and each camera's frame is compared with the reference
`unibidex camera render` gives for that row's instant (from the session's raw MCAP log).

Runs in the venv of scripts/check-lerobot.sh (Python 3.12, lerobot[dataset], pytest, mcap).
"""

import json
import os
import subprocess
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from mcap.reader import make_reader
from PIL import Image

REPO = Path(__file__).resolve().parents[2]
FPS = 30
CAMERAS = ["scene", "wrist_left", "wrist_right"]
SESSIONS = [["--seed", "0", "--duration", "8"], ["--seed", "1", "--duration", "4"]]
PSNR_MIN = 30.0


@pytest.fixture(scope="session")
def cli():
    p = Path(os.environ.get("UNIBIDEX_BIN", REPO / "target/debug/unibidex"))
    if not p.is_absolute():
        p = REPO / p
    if not p.exists():
        subprocess.run(["cargo", "build", "-p", "unibidex-cli"], cwd=REPO, check=True)
    return p


def run(cli, *args):
    out = subprocess.run([str(cli), *map(str, args)], capture_output=True, text=True, timeout=900)
    assert out.returncode == 0, out.stderr
    return out


def episode_starts(mcap_path):
    """Stamps (ns) of the first /control/cycle after each saved episode's `start` event."""
    events, pending, firsts = [], False, []
    with open(mcap_path, "rb") as f:
        for _, channel, m in make_reader(f).iter_messages(log_time_order=False):
            if channel.topic == "/recorder/episode":
                e = json.loads(m.data)["event"]
                events.append(e)
                if e == "start":
                    pending = True
            elif channel.topic == "/control/cycle" and pending:
                firsts.append(json.loads(m.data)["stamp_ns"])
                pending = False
    saved = [events[i + 1] == "stop" for i, e in enumerate(events) if e == "start" and i + 1 < len(events)]
    return [t for t, ok in zip(firsts, saved) if ok]


@pytest.fixture(scope="module")
def recorded(cli, tmp_path_factory):
    """The dataset and, per row, (session args, instant ns) and the rendered references."""
    base = tmp_path_factory.mktemp("lerobot")
    root = base / "ds"
    rows = []  # global row -> (session index, instant)
    timings = {}
    for si, session in enumerate(SESSIONS):
        before = set((root / "raw").glob("*.mcap")) if (root / "raw").exists() else set()
        t = time.monotonic()
        run(cli, "sim", "--record", root, *session)
        timings[f"record {si}"] = time.monotonic() - t
        (log,) = set((root / "raw").glob("*.mcap")) - before
        info = json.loads((root / "meta/info.json").read_text())
        starts = episode_starts(log)
        first = len(rows)
        # The episodes this session added: lengths from the episodes metadata.
        eps = pd.concat([pd.read_parquet(p) for p in sorted((root / "meta/episodes").glob("*/*.parquet"))])
        eps = eps.sort_values("episode_index")
        new = eps[eps["dataset_from_index"] >= first]
        assert len(new) == len(starts) >= 1
        for t0, (_, e) in zip(starts, new.iterrows()):
            assert e["dataset_from_index"] == len(rows)
            rows += [(si, t0 + k * 1_000_000_000 // FPS) for k in range(int(e["length"]))]
        assert len(rows) == info["total_frames"]
        t = time.monotonic()
        for cam in CAMERAS:
            instants = sorted({ns for s, ns in rows[first:] if s == si})
            run(cli, "camera", "render", "--camera", cam, "--at", ",".join(map(str, instants)),
                "--out", base / f"ref-{si}", *session)
        timings[f"render {si}"] = time.monotonic() - t
    print("timings s:", {k: round(v, 1) for k, v in timings.items()})
    return root, rows, base


def reference(base, cam, si, ns):
    return np.asarray(Image.open(base / f"ref-{si}" / f"{cam}-{ns}.ppm").convert("RGB"), np.float64)


@pytest.mark.parametrize("backend", ["pyav", "torchcodec"])
def test_every_row_of_every_camera_is_the_rendered_tick(recorded, backend):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    root, rows, base = recorded
    ds = LeRobotDataset("unibidex/sim-cameras", root=root, video_backend=backend)
    keys = [f"observation.images.{c}" for c in CAMERAS]
    assert sorted(ds.meta.video_keys) == sorted(keys)
    assert len(ds) == len(rows) == ds.meta.total_frames
    assert ds.meta.total_episodes == 3  # two in the first session, one appended

    t = time.monotonic()
    psnrs = {c: [] for c in CAMERAS}
    bad = []
    for i in range(len(ds)):
        item = ds[i]
        assert int(item["index"]) == i
        si, ns = rows[i]
        for c, k in zip(CAMERAS, keys):
            x = item[k]
            assert tuple(x.shape) == (3, 480, 640), (i, k, tuple(x.shape))
            assert x.dtype.is_floating_point
            img = x.permute(1, 2, 0).numpy().astype(np.float64) * 255.0
            assert img.min() >= -1e-3 and img.max() <= 255.0 + 1e-3
            mse = np.mean((img - reference(base, c, si, ns)) ** 2)
            p = 10 * np.log10(255.0**2 / mse) if mse > 0 else float("inf")
            psnrs[c].append(p)
            if p < PSNR_MIN:
                bad.append((i, c, round(p, 1)))
    elapsed = time.monotonic() - t
    print(f"{backend}: {len(ds)} rows in {elapsed:.1f} s; PSNR dB min/median:",
          {c: (round(min(v), 1), round(float(np.median(v)), 1)) for c, v in psnrs.items()})
    assert not bad, f"{backend}: {len(bad)} frames differ from the rendered tick (row, camera, PSNR): {bad[:20]}"
