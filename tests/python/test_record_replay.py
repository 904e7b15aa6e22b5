"""Closed-loop replay of a recorded raw log: the recorded device samples go through the full
control stack again. Through the same controller the commands are reproduced exactly
(deterministic); through another controller they are its own. Read back with the `mcap` package."""

import glob
import json
import os
import subprocess
from pathlib import Path

import pytest
from mcap.reader import make_reader

REPO = Path(__file__).resolve().parents[2]


def _bin(env, default):
    p = Path(os.environ.get(env, REPO / default))
    return p if p.is_absolute() else REPO / p


@pytest.fixture(scope="module")
def exes():
    synth = _bin("UNIBIDEX_RECORD_SYNTH", "target/debug/examples/synth")
    cli = _bin("UNIBIDEX_BIN", "target/debug/unibidex")
    if not synth.exists():
        subprocess.run(["cargo", "build", "-p", "unibidex-record", "--example", "synth"], cwd=REPO, check=True)
    if not cli.exists():
        subprocess.run(["cargo", "build", "-p", "unibidex-cli"], cwd=REPO, check=True)
    return synth, cli


def commands(root: Path):
    log = next((root / "raw").glob("*.mcap"))
    with open(log, "rb") as f:
        return [json.loads(m.data) for _, _, m in make_reader(f).iter_messages(topics=["/follower/command"])]


def strip(c):
    return {k: v for k, v in c.items() if k != "tick"}


def replay(cli, log, out, *extra):
    r = subprocess.run([str(cli), "replay", str(log), "--follower", "kinematic", "--record", str(out), "--json", *extra],
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout.strip().splitlines()[-1])


def test_replay_reproduces_commands_and_another_controller_gives_its_own(exes, tmp_path):
    synth, cli = exes
    subprocess.run([str(synth), str(tmp_path / "src"), "--episodes", "1", "--seconds", "1.0"], check=True,
                   capture_output=True)
    src_log = next((tmp_path / "src/raw").glob("*.mcap"))

    a = replay(cli, src_log, tmp_path / "a")
    assert a["recording"]["episodes_saved"] == 1
    log_a = next((tmp_path / "a/raw").glob("*.mcap"))
    b = replay(cli, log_a, tmp_path / "b")
    ca, cb = commands(tmp_path / "a"), commands(tmp_path / "b")
    assert len(ca) > 300 and len(ca) == len(cb)
    assert [strip(c) for c in ca] == [strip(c) for c in cb]
    assert a["ticks"] == b["ticks"]

    c = replay(cli, log_a, tmp_path / "c", "--controller", "naive-vr")
    cc = commands(tmp_path / "c")
    assert len(cc) == len(ca)
    differing = sum(strip(x) != strip(y) for x, y in zip(ca, cc))
    assert differing > len(ca) // 2
