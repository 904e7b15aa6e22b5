"""`unibidex eval --quick`: the report's structure (Table I shape, JSON form of the issue, SVG
plots) and determinism (two runs with the same seed give identical JSON)."""

import json
import os
import subprocess
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
SUBTASKS = [
    "item-unpacking",
    "shelf-organization",
    "towel-folding",
    "towel-placement",
    "clamp-attachment",
]
CELLS = [("vr", "unibidex"), ("vr", "naive-vr"), ("lf", "unibidex"), ("lf", "naive-lf")]


def _bin():
    p = Path(os.environ.get("UNIBIDEX_BIN", REPO / "target/debug/unibidex"))
    p = p if p.is_absolute() else REPO / p
    if not p.exists():
        subprocess.run(["cargo", "build", "-p", "unibidex-cli"], cwd=REPO, check=True)
    return p


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    cli = _bin()
    out = tmp_path_factory.mktemp("eval")
    procs = []
    # Two identical runs side by side, one worker thread each.
    for k in range(2):
        cmd = [str(cli), "eval", "--quick", "--seed", "5", "--json", "--threads", "1",
               "--no-progress", "--report", str(out / f"report{k}")]
        procs.append(subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True))
    res = []
    for p in procs:
        stdout, stderr = p.communicate(timeout=600)
        assert p.returncode == 0, stderr
        res.append(stdout)
    return out, res


def test_json_has_the_shape_of_table_one(runs):
    _, (a, _) = runs
    doc = json.loads(a)
    assert doc["trials"] >= 1
    n = doc["trials"]
    assert [(r["modality"], r["controller"]) for r in doc["results"]] == CELLS
    for r in doc["results"]:
        assert [s["name"] for s in r["subtasks"]] == SUBTASKS
        for s in r["subtasks"] + [r["overall"]]:
            assert s["trials"] == n
            assert 0 <= s["successes"] <= n
            t = s["time_s"]
            if s["successes"] == 0:
                assert t["mean"] is None and t["std"] is None
            else:
                assert t["mean"] > 0 and t["std"] >= 0
        # The routine succeeds only when every subtask does.
        assert r["overall"]["successes"] <= min(s["successes"] for s in r["subtasks"])
        for s in r["subtasks"]:
            assert sum(s["failures"].values()) == n - s["successes"]
        m = r["metrics"]
        for key in ["tracking_error_mean_m", "jerk_rms_m_s3", "ik_residual_mean",
                    "min_manipulability", "min_inter_arm_distance_m", "stalled_s_mean"]:
            assert key in m and m[key] >= 0


def test_same_seed_gives_identical_json(runs):
    _, (a, b) = runs
    assert a == b


def test_report_folder_has_table_json_and_plots(runs):
    out, (a, _) = runs
    rep = out / "report0"
    table = (rep / "table.md").read_text()
    assert "Item Unpacking Time (s)" in table and "Overall Time (s)" in table
    for name in ["UniBiDex (VR)", "Naive VR", "UniBiDex (LF)", "Naive LF"]:
        assert name in table
    assert json.loads((rep / "summary.json").read_text()) == json.loads(a)
    svgs = ["success.svg", "times.svg"] + [f"trace-{m}-{c}.svg" for m, c in CELLS]
    for s in svgs:
        root = ET.parse(rep / s).getroot()
        assert root.tag.endswith("svg")
        assert len(list(root.iter())) > 10, s
    # Bars: one per method and per subtask plus overall.
    bars = [e for e in ET.parse(rep / "success.svg").getroot().iter() if e.tag.endswith("rect") and e.find("{http://www.w3.org/2000/svg}title") is not None]
    assert len(bars) == len(CELLS) * (len(SUBTASKS) + 1)
    assert (rep / "index.html").exists()
    assert (out / "report0" / "summary.json").read_text() == (out / "report1" / "summary.json").read_text()
