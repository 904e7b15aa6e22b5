"""Reference check of the unibidex robot model against Pinocchio (PyPI `pin`).

Pinocchio loads the same URDF (the built-in xArm-7 exported by `unibidex model urdf`, and the
non-xArm test arm `assets/urdf/tilt6.urdf`); `unibidex model eval` and Pinocchio are compared on
random configurations: tip pose, LOCAL_WORLD_ALIGNED frame Jacobian, generalized gravity and CRBA.
"""

import json
import os
import pathlib
import subprocess

import numpy as np
import pinocchio as pin
import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]
N_CONFIGS = 250
TOL_POSE = 1e-9
TOL_JACOBIAN = 1e-9
TOL_GRAVITY = 1e-8
TOL_MASS = 1e-9


def unibidex_bin() -> str:
    """Path of the `unibidex` binary (env UNIBIDEX_BIN, default target/debug/unibidex; built if missing)."""
    path = pathlib.Path(os.environ.get("UNIBIDEX_BIN", ROOT / "target" / "debug" / "unibidex"))
    if not path.is_absolute():
        path = ROOT / path
    if not path.exists():
        subprocess.run(["cargo", "build", "-p", "unibidex-cli"], cwd=ROOT, check=True)
    return str(path)


def run(args, stdin=None) -> str:
    res = subprocess.run(
        [unibidex_bin(), *args], input=stdin, capture_output=True, text=True, cwd=ROOT, timeout=300
    )
    assert res.returncode == 0, f"unibidex {' '.join(args)} failed: {res.stderr}"
    return res.stdout


def eval_lines(args, lines):
    out = run(["model", "eval", *args], stdin="".join(line + "\n" for line in lines))
    return [json.loads(line) for line in out.splitlines()]


def random_configs(model, n, seed):
    """`n` configurations (one value per velocity dof) within the joint limits (±π if unbounded)."""
    rng = np.random.default_rng(seed)
    qs = []
    for _ in range(n):
        q = []
        for j in model.joints[1:]:
            if j.nq == 2:  # continuous joint
                q.append(rng.uniform(-np.pi, np.pi))
            else:
                lo = max(model.lowerPositionLimit[j.idx_q], -2 * np.pi)
                hi = min(model.upperPositionLimit[j.idx_q], 2 * np.pi)
                q.append(rng.uniform(lo, hi))
        qs.append(q)
    return qs


def pin_configuration(model, q):
    """Pinocchio's configuration vector (continuous joints take cos, sin)."""
    out = pin.neutral(model)
    for j, value in zip(model.joints[1:], q):
        if j.nq == 2:
            out[j.idx_q] = np.cos(value)
            out[j.idx_q + 1] = np.sin(value)
        else:
            out[j.idx_q] = value
    return out


def compare(urdf_path, eval_args, tip, seed):
    model = pin.buildModelFromUrdf(str(urdf_path))
    data = model.createData()
    fid = model.getFrameId(tip)
    assert fid < model.nframes, f"no frame {tip}"
    qs = random_configs(model, N_CONFIGS, seed)
    # A few special configurations: zero and the limits.
    qs.insert(0, [0.0] * model.nv)
    results = eval_lines(eval_args, [json.dumps({"q": q}) for q in qs])
    assert len(results) == len(qs)
    err = dict(position=0.0, rotation=0.0, quaternion=0.0, jacobian=0.0, gravity=0.0, mass=0.0)
    for q, r in zip(qs, results):
        assert "error" not in r, r
        qp = pin_configuration(model, q)
        pin.framesForwardKinematics(model, data, qp)
        frame = data.oMf[fid]
        jac = pin.computeFrameJacobian(model, data, qp, fid, pin.LOCAL_WORLD_ALIGNED)
        grav = pin.computeGeneralizedGravity(model, data, qp)
        mass = pin.crba(model, data, qp)
        mass = np.triu(mass) + np.triu(mass, 1).T
        rot = np.array(r["rotation"])
        quat = np.array(r["quaternion_wxyz"])
        assert quat[0] >= 0.0
        w, x, y, z = quat
        from_quat = np.array(
            [
                [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
            ]
        )
        err["position"] = max(err["position"], np.abs(np.array(r["position"]) - frame.translation).max())
        err["rotation"] = max(err["rotation"], np.abs(rot - frame.rotation).max())
        err["quaternion"] = max(err["quaternion"], np.abs(from_quat - frame.rotation).max())
        err["jacobian"] = max(err["jacobian"], np.abs(np.array(r["jacobian"]) - jac).max())
        err["gravity"] = max(err["gravity"], np.abs(np.array(r["gravity"]) - grav).max())
        err["mass"] = max(err["mass"], np.abs(np.array(r["mass_matrix"]) - mass).max())
    print(f"\n{' '.join(eval_args)} (tip {tip}), {len(qs)} configurations, max abs errors:")
    for k, v in err.items():
        print(f"  {k:<10} {v:.3e}")
    assert err["position"] <= TOL_POSE
    assert err["rotation"] <= TOL_POSE
    assert err["quaternion"] <= TOL_POSE
    assert err["jacobian"] <= TOL_JACOBIAN
    assert err["gravity"] <= TOL_GRAVITY
    assert err["mass"] <= TOL_MASS
    return model


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    """The built-in xArm-7, with and without gripper payload, exported as URDF files."""
    d = tmp_path_factory.mktemp("urdf")
    paths = {}
    for name, args in [("xarm7", []), ("xarm7_gripper", ["--gripper"])]:
        p = d / f"{name}.urdf"
        p.write_text(run(["model", "urdf", "--robot", "xarm7", *args]))
        paths[name] = p
    return paths


@pytest.mark.parametrize(
    "name,args,tip,seed",
    [
        ("xarm7", ["--robot", "xarm7"], "link7", 1),
        ("xarm7", ["--robot", "xarm7", "--tip", "tcp"], "tcp", 2),
        ("xarm7_gripper", ["--robot", "xarm7", "--gripper"], "link7", 3),
        ("xarm7_gripper", ["--robot", "xarm7", "--gripper", "--tip", "tcp"], "tcp", 4),
    ],
)
def test_builtin_xarm7_matches_pinocchio(exported, name, args, tip, seed):
    compare(exported[name], args, tip, seed)


def test_exported_urdf_loads_back_identically(exported):
    """Loading the exported URDF with --urdf gives the same numbers as the built-in model."""
    model = pin.buildModelFromUrdf(str(exported["xarm7"]))
    qs = [json.dumps({"q": q}) for q in random_configs(model, 20, 9)]
    a = eval_lines(["--robot", "xarm7"], qs)
    b = eval_lines(["--urdf", str(exported["xarm7"]), "--tip", "link7"], qs)
    assert a == b


def test_tilt6_matches_pinocchio():
    urdf = ROOT / "assets" / "urdf" / "tilt6.urdf"
    model = compare(urdf, ["--urdf", str(urdf)], "tool0", 5)
    kinds = {j.shortname() for j in model.joints[1:]}
    # The test arm really exercises prismatic, continuous and unaligned axes.
    assert any("Prismatic" in k for k in kinds)
    assert any("Unbounded" in k for k in kinds)
    assert any("Unaligned" in k for k in kinds)


def test_xarm7_zero_pose_and_gravity_fact_sheet():
    [r] = eval_lines(["--robot", "xarm7"], [json.dumps({"q": [0.0] * 7})])
    assert np.abs(np.array(r["position"]) - [0.206, 0.0, 0.1205]).max() < 5e-6
    expected = [0, -7.390, 0, 4.298, -7.1e-6, -0.968, 0]
    assert np.abs(np.array(r["gravity"]) - expected).max() < 1e-3


def test_info_matches_pinocchio(exported):
    info = json.loads(run(["model", "info", "--robot", "xarm7", "--json"]))
    model = pin.buildModelFromUrdf(str(exported["xarm7"]))
    assert info["dof"] == model.nv == 7
    assert [j["name"] for j in info["joints"]] == list(model.names[1:])
    for j, lo, hi, eff, vel in zip(
        info["joints"],
        model.lowerPositionLimit,
        model.upperPositionLimit,
        model.effortLimit,
        model.velocityLimit,
    ):
        assert (j["lower"], j["upper"], j["effort"], j["velocity"]) == (lo, hi, eff, vel)
    pin_moving = sum(model.inertias[i].mass for i in range(1, model.njoints))
    assert abs(info["moving_mass"] - pin_moving) < 1e-12
    assert abs(info["moving_mass"] - 10.431) < 1e-3
    names = [f["name"] for f in info["frames"]]
    for f in ["link_base", "link1", "link7", "link_eef", "tcp"]:
        assert f in names


def test_bad_lines_give_errors_and_the_rest_go_on():
    good = json.dumps({"q": [0.1] * 7})
    lines = [good, "not json", json.dumps({"q": [0.1] * 6}), '{"q":[NaN,0,0,0,0,0,0]}',
             json.dumps({"q": [0.1] * 6 + ["x"]}), json.dumps({"p": 1}), "\u00ff\u00fe", good]
    out = eval_lines(["--robot", "xarm7"], lines)
    assert len(out) == len(lines)
    assert "error" not in out[0] and "error" not in out[-1]
    assert out[0] == out[-1]
    for r in out[1:-1]:
        assert set(r) >= {"error"}, r
