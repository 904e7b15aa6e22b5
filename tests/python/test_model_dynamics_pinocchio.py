"""Reference check of the velocity-dependent dynamics against Pinocchio (PyPI `pin`).

`unibidex model eval` with `{"q", "v", "a"}` lines gives RNEA, the Coriolis matrix C(q, v),
C(q, v)ᵀ v and the momentum M(q) v; Pinocchio computes the same from the same URDF (the built-in
xArm-7 with and without the gripper payload, and the test arm `assets/urdf/tilt6.urdf` with
prismatic, continuous and unaligned joints) at random states.

`C` is not unique: any factorisation with `C q̇` the Coriolis and centrifugal torque and
`Ṁ = C + Cᵀ` serves a momentum observer. Ours (`Σ Jᵢᵀ (Iᵢ J̇ᵢ + Vᵢ ×* Iᵢ Jᵢ)`) differs entry by
entry from Pinocchio's, so the check is on what is unique: `C q̇`, `C + Cᵀ` (= Ṁ) and `Cᵀ q̇`.
"""

import json

import numpy as np
import pinocchio as pin
import pytest

from test_model_pinocchio import ROOT, eval_lines, pin_configuration, random_configs, run

N_STATES = 200
TOL_RNEA = 1e-8
TOL_CORIOLIS = 1e-9
TOL_MOMENTUM = 1e-10


def compare(urdf_path, eval_args, seed):
    model = pin.buildModelFromUrdf(str(urdf_path))
    data = model.createData()
    rng = np.random.default_rng(seed)
    qs = random_configs(model, N_STATES, seed)
    vs = [list(rng.uniform(-3.14, 3.14, model.nv)) for _ in qs]
    acc = [list(rng.uniform(-10.0, 10.0, model.nv)) for _ in qs]
    lines = [json.dumps({"q": q, "v": v, "a": a}) for q, v, a in zip(qs, vs, acc)]
    results = eval_lines(eval_args, lines)
    assert len(results) == len(qs)
    err = dict(rnea=0.0, coriolis_vector=0.0, mass_matrix_dot=0.0, coriolis_t_v=0.0, momentum=0.0)
    for q, v, a, r in zip(qs, vs, acc, results):
        assert "error" not in r, r
        qp = pin_configuration(model, q)
        v = np.array(v)
        a = np.array(a)
        tau = pin.rnea(model, data, qp, v, a)
        c = pin.computeCoriolisMatrix(model, data, qp, v)
        m = pin.crba(model, data, qp)
        m = np.triu(m) + np.triu(m, 1).T
        nle = pin.nonLinearEffects(model, data, qp, v)
        g = pin.computeGeneralizedGravity(model, data, qp)
        ours_c = np.array(r["coriolis"])
        err["rnea"] = max(err["rnea"], np.abs(np.array(r["rnea"]) - tau).max())
        err["coriolis_vector"] = max(err["coriolis_vector"], np.abs(ours_c @ v - (nle - g)).max())
        err["mass_matrix_dot"] = max(err["mass_matrix_dot"], np.abs(ours_c + ours_c.T - (c + c.T)).max())
        err["coriolis_t_v"] = max(err["coriolis_t_v"], np.abs(np.array(r["coriolis_t_v"]) - c.T @ v).max())
        err["momentum"] = max(err["momentum"], np.abs(np.array(r["momentum"]) - m @ v).max())
    print(f"\n{' '.join(eval_args)}, {len(qs)} states, max abs errors:")
    for k, val in err.items():
        print(f"  {k:<16} {val:.3e}")
    assert err["rnea"] <= TOL_RNEA
    assert err["coriolis_vector"] <= TOL_RNEA
    assert err["mass_matrix_dot"] <= TOL_CORIOLIS
    assert err["coriolis_t_v"] <= TOL_CORIOLIS
    assert err["momentum"] <= TOL_MOMENTUM


@pytest.mark.parametrize("name,args,seed", [("xarm7", [], 11), ("xarm7_gripper", ["--gripper"], 12)])
def test_xarm7_dynamics_match_pinocchio(tmp_path, name, args, seed):
    urdf = tmp_path / f"{name}.urdf"
    urdf.write_text(run(["model", "urdf", "--robot", "xarm7", *args]))
    compare(urdf, ["--robot", "xarm7", *args], seed)


def test_tilt6_dynamics_match_pinocchio():
    urdf = ROOT / "assets" / "urdf" / "tilt6.urdf"
    compare(urdf, ["--urdf", str(urdf)], 13)


def test_acceleration_needs_velocity():
    [r] = eval_lines(["--robot", "xarm7"], [json.dumps({"q": [0.0] * 7, "a": [0.0] * 7})])
    assert "error" in r
