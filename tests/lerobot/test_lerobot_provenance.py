"""The provenance unibidex stores in a dataset (the `unibidex/*` columns of meta/episodes and the
`unibidex` key of meta/info.json) does not stop the real LeRobot library (0.7.1) from loading it.

A `sim --record` session (naive-vr, no cameras, cut off inside its second motion) is recorded;
the raw log of a second session (unibidex, leader-arm modality) is exported into the same
directory (twice: the second export adds nothing), which adds a second episodes-metadata file. `LeRobotDataset` opens the dataset, every
row is read, and the episodes table LeRobot loads carries the columns with the recorded values.

Runs in the venv of scripts/check-lerobot.sh (Python 3.12, lerobot[dataset], pytest, mcap).
"""

import json
import subprocess
from pathlib import Path

from test_lerobot_video import cli, run  # noqa: F401  (cli is a fixture)


def test_lerobot_loads_a_dataset_with_unibidex_provenance(cli, tmp_path):
    root = tmp_path / "ds"
    run(cli, "sim", "--follower", "kinematic", "--record", root, "--duration", "6",
        "--controller", "naive-vr", "--modality", "vr")
    other = tmp_path / "other"
    run(cli, "sim", "--follower", "kinematic", "--record", other, "--duration", "5",
        "--modality", "lf")
    log = next((other / "raw").glob("*.mcap"))
    # Its first motion is complete, its second cut off: dropped here.
    run(cli, "dataset", "export", "--drop-partial", log, root)
    out = run(cli, "dataset", "export", "--drop-partial", log, root)
    assert "1 already in the dataset" in out.stdout

    info = json.loads((root / "meta/info.json").read_text())
    assert info["unibidex"]["controllers"] == ["naive-vr", "unibidex"]
    assert info["unibidex"]["modalities"] == ["lf", "vr"]
    assert info["unibidex"]["cut_off_episodes"] == 1
    assert len(list((root / "meta/episodes").glob("*/*.parquet"))) == 2

    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    ds = LeRobotDataset("unibidex/provenance", root=root)
    assert ds.meta.total_episodes == 3
    assert len(ds) == ds.meta.total_frames == info["total_frames"]
    for i in range(len(ds)):
        row = ds[i]
        assert int(row["episode_index"]) in (0, 1, 2)
    eps = ds.meta.episodes
    for col in ["unibidex/controller", "unibidex/modality", "unibidex/version", "unibidex/source_log",
                "unibidex/source_start_tick", "unibidex/cut_off"]:
        assert col in eps.column_names, col
    assert list(eps["unibidex/controller"]) == ["naive-vr", "naive-vr", "unibidex"]
    assert list(eps["unibidex/modality"]) == ["vr", "vr", "lf"]
    assert list(eps["unibidex/cut_off"]) == [False, True, False]
    sources = list(eps["unibidex/source_log"])
    assert sources[0] == sources[1] != sources[2]
    assert all(len(s) == 32 for s in sources)


def test_lerobot_loads_an_older_dataset_appended_to(cli, tmp_path):
    """A dataset written before the columns existed, appended to: its old episodes file gets the
    columns (empty), so LeRobot, which loads every episodes file as one table, still opens it."""
    import pyarrow.parquet as pq

    root = tmp_path / "ds"
    run(cli, "sim", "--follower", "kinematic", "--record", root, "--duration", "5")
    old = next((root / "meta/episodes").glob("*/*.parquet"))
    t = pq.read_table(old)
    pq.write_table(t.drop([c for c in t.column_names if c.startswith("unibidex/")]), old)
    info = json.loads((root / "meta/info.json").read_text())
    del info["unibidex"]
    (root / "meta/info.json").write_text(json.dumps(info, indent=2))

    run(cli, "sim", "--follower", "kinematic", "--record", root, "--duration", "5")
    files = sorted((root / "meta/episodes").glob("*/*.parquet"))
    assert len(files) == 2
    for f in files:
        assert "unibidex/source_log" in pq.read_schema(f).names, f

    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    ds = LeRobotDataset("unibidex/older", root=root)
    assert ds.meta.total_episodes == 4
    assert len(ds) == ds.meta.total_frames
    for i in range(len(ds)):
        ds[i]
    sources = list(ds.meta.episodes["unibidex/source_log"])
    assert sources[:2] == [None, None] and all(sources[2:])
