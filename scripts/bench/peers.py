"""Per-step cost of comparable differential-IK steps in peer libraries, on the project's xArm-7.

Peers (PyPI, versions pinned in scripts/bench/requirements-peers.txt):
- placo (Rhoban; C++ QP solver behind Python bindings): one arm and two arms in one QP.
- mink (MuJoCo kinematics, QP through qpsolvers, DAQP by default): one arm and two arms.

Every peer runs on the model that `unibidex model urdf` exports (the two-arm model places two
copies at y = +0.3 m (left) and y = -0.3 m (right), as the built-in cell does). Each step is
timed on its own with time.perf_counter_ns, after a warm-up, while the tip targets move along a
small smooth path (a 2 cm circle and a ±0.1 rad twist about the tool axis at 0.5 Hz, 250 Hz
steps), so every step solves a fresh problem. The empty-loop row is the same timed loop with
nothing in the body: the timer pair and loop cost that every Python figure includes.

Usage:
  python scripts/bench/peers.py bench [--json] [--steps N] [--urdf FILE]
  python scripts/bench/peers.py table --unibidex U.json [U2.json ...] --peers P.json [P2.json ...]

`bench` exports the URDF with $UNIBIDEX_BIN (default target/release/unibidex) unless --urdf is
given. `table` prints one Markdown table from `unibidex bench --json` outputs and `bench --json`
outputs of the same run(s); with several runs it shows the median of the runs' medians and the
range in brackets.
"""

import argparse
import json
import os
import pathlib
import platform
import statistics
import subprocess
import sys
import tempfile
import time
import xml.etree.ElementTree as ET

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[2]
DT = 0.004  # 250 Hz, the pipeline's default rate
TIP = "tcp"
# The "ready" pair of config/qref-xarm7-bimanual.toml (the cell's start configuration).
READY = np.array([0.0, -0.2932, 0.0, 0.7850, 0.0, 1.0783, 0.0])
BASE_Y = {"l_": 0.3, "r_": -0.3}
VELOCITY_LIMIT = 3.14  # rad/s, the URDF's joint velocity limit
POSITION_COST = 1.0
ORIENTATION_COST = 0.5  # as the pipeline's rotation_weight
POSTURE_COST = 1e-3
DAMPING = 1e-3

# What each step includes, for the table.
INCLUDES = {
    "empty": "timer pair + Python loop, nothing else",
    "placo-1": "set target; update_kinematics; solve(True): frame task, posture (joints) task, "
               "regularisation, joint position + velocity limits (7 DoF QP)",
    "placo-2": "as above, both arms in one QP (14 DoF)",
    "mink-1": "set target; solve_ik (frame task, posture task, configuration + velocity "
              "limits, {solver}); integrate_inplace (7 DoF)",
    "mink-2": "as above with two frame tasks, one QP (14 DoF)",
}


# ---------------------------------------------------------------------------------------------
# Models


def export_urdf() -> str:
    binary = os.environ.get("UNIBIDEX_BIN", str(ROOT / "target" / "release" / "unibidex"))
    return subprocess.run([binary, "model", "urdf", "--robot", "xarm7"], check=True,
                          capture_output=True, text=True).stdout


def two_arm_urdf(one: str) -> str:
    """Two prefixed copies of the one-arm URDF under a fixed world link, bases at y = ±0.3 m."""
    src = ET.fromstring(one)
    robot = ET.Element("robot", name="xarm7_bimanual")
    ET.SubElement(robot, "link", name="world")
    for prefix, y in BASE_Y.items():
        for el in src:
            e = ET.fromstring(ET.tostring(el))
            if e.tag not in ("link", "joint"):
                continue
            e.set("name", prefix + e.get("name"))
            if e.tag == "joint":
                for tag in ("parent", "child"):
                    c = e.find(tag)
                    c.set("link", prefix + c.get("link"))
            robot.append(e)
        j = ET.SubElement(robot, "joint", name=prefix + "base_mount", type="fixed")
        ET.SubElement(j, "parent", link="world")
        ET.SubElement(j, "child", link=prefix + "link_base")
        ET.SubElement(j, "origin", xyz=f"0 {y} 0", rpy="0 0 0")
    return ET.tostring(robot, encoding="unicode")


def mujoco_xml(urdf: str) -> str:
    """The URDF with MuJoCo's compiler extension: keep the massless tip bodies (fusestatic off),
    no visuals, limits from the URDF's ranges."""
    robot = ET.fromstring(urdf)
    ext = ET.Element("mujoco")
    ET.SubElement(ext, "compiler", fusestatic="false", discardvisual="true",
                  autolimits="true", angle="radian")
    robot.insert(0, ext)
    return ET.tostring(robot, encoding="unicode")


# ---------------------------------------------------------------------------------------------
# Target path and timing


def rot_z(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def target_path(t0: np.ndarray, n: int, phase: float = 0.0) -> list:
    """n 4x4 targets: t0 moved along a 2 cm circle in the world y-z plane and twisted by up to
    0.1 rad about its own z axis, at 0.5 Hz with DT steps."""
    out = []
    for k in range(n):
        w = 2.0 * np.pi * 0.5 * k * DT + phase
        t = t0.copy()
        t[:3, 3] += 0.02 * np.array([0.0, np.cos(w) - 1.0, np.sin(w)])
        t[:3, :3] = t0[:3, :3] @ rot_z(0.1 * np.sin(w))
        out.append(t)
    return out


def time_steps(step, n_steps: int, warmup: int) -> np.ndarray:
    """Calls step(k) for k in [0, warmup + n_steps) and returns the n_steps last durations, ns."""
    clock = time.perf_counter_ns
    for k in range(warmup):
        step(k)
    out = np.empty(n_steps)
    for i in range(n_steps):
        k = warmup + i
        t0 = clock()
        step(k)
        out[i] = clock() - t0
    return out


def summary(samples: np.ndarray) -> dict:
    return {"median_ns": float(np.median(samples)), "p99_ns": float(np.percentile(samples, 99)),
            "steps": int(samples.size)}


# ---------------------------------------------------------------------------------------------
# Peers


def placo_case(path: str, prefixes: list, n_steps: int, warmup: int, placo) -> tuple:
    robot = placo.RobotWrapper(path, placo.Flags.ignore_collisions)
    joints = [p + f"joint{i + 1}" for p in prefixes for i in range(7)]
    for j, v in zip(joints, np.tile(READY, len(prefixes))):
        robot.set_joint(j, float(v))
    robot.update_kinematics()
    solver = placo.KinematicsSolver(robot)
    solver.mask_fbase(True)
    solver.dt = DT
    solver.enable_joint_limits(True)
    solver.enable_velocity_limits(True)
    for j in joints:
        robot.set_velocity_limit(j, VELOCITY_LIMIT)
    tasks, paths = [], []
    for i, p in enumerate(prefixes):
        t0 = robot.get_T_world_frame(p + TIP)
        task = solver.add_frame_task(p + TIP, t0)
        task.configure(p + TIP, "soft", POSITION_COST, ORIENTATION_COST)
        tasks.append(task)
        paths.append(target_path(t0, warmup + n_steps, phase=np.pi * i))
    posture = solver.add_joints_task()
    posture.set_joints({j: float(v) for j, v in zip(joints, np.tile(READY, len(prefixes)))})
    posture.configure("posture", "soft", POSTURE_COST)
    solver.add_regularization_task(DAMPING)

    def step(k):
        for task, path in zip(tasks, paths):
            task.T_world_frame = path[k]
        robot.update_kinematics()
        solver.solve(True)

    samples = time_steps(step, n_steps, warmup)
    err = max(float(np.linalg.norm(robot.get_T_world_frame(p + TIP)[:3, 3] - path[-1][:3, 3]))
              for p, path in zip(prefixes, paths))
    return samples, err


def mink_case(xml: str, prefixes: list, n_steps: int, warmup: int, solver: str,
              mink, mujoco) -> tuple:
    model = mujoco.MjModel.from_xml_string(xml)
    q0 = np.tile(READY, len(prefixes))
    assert model.nq == q0.size, (model.nq, q0.size)
    configuration = mink.Configuration(model, q0.copy())
    frame_tasks, paths = [], []
    for i, p in enumerate(prefixes):
        t0 = configuration.get_transform_frame_to_world(p + TIP, "body").as_matrix()
        task = mink.FrameTask(p + TIP, "body", position_cost=POSITION_COST,
                              orientation_cost=ORIENTATION_COST)
        frame_tasks.append(task)
        paths.append([mink.SE3.from_matrix(t) for t in
                      target_path(t0, warmup + n_steps, phase=np.pi * i)])
    posture = mink.PostureTask(model, cost=POSTURE_COST)
    posture.set_target(q0)
    tasks = frame_tasks + [posture]
    velocities = {model.joint(j).name: VELOCITY_LIMIT for j in range(model.njnt)}
    limits = [mink.ConfigurationLimit(model), mink.VelocityLimit(model, velocities)]

    def step(k):
        for task, path in zip(frame_tasks, paths):
            task.set_target(path[k])
        v = mink.solve_ik(configuration, tasks, DT, solver, damping=DAMPING, limits=limits)
        configuration.integrate_inplace(v, DT)

    samples = time_steps(step, n_steps, warmup)
    err = max(float(np.linalg.norm(
        configuration.get_transform_frame_to_world(p + TIP, "body").translation()
        - path[-1].translation())) for p, path in zip(prefixes, paths))
    return samples, err


def check_models(one_path: str, two_xml: str, placo, mujoco):
    """Both peers see the same kinematics: the tip of the ready configuration agrees."""
    robot = placo.RobotWrapper(one_path, placo.Flags.ignore_collisions)
    for i, v in enumerate(READY):
        robot.set_joint(f"joint{i + 1}", float(v))
    robot.update_kinematics()
    tip = robot.get_T_world_frame(TIP)[:3, 3]
    model = mujoco.MjModel.from_xml_string(two_xml)
    data = mujoco.MjData(model)
    data.qpos[:] = np.tile(READY, 2)
    mujoco.mj_kinematics(model, data)
    for p, y in BASE_Y.items():
        d = np.linalg.norm(data.body(p + TIP).xpos - (tip + [0.0, y, 0.0]))
        if d > 1e-6:
            raise SystemExit(f"placo and MuJoCo disagree on the {p}{TIP} position by {d:.2e} m")


def bench(args) -> dict:
    try:
        import mink
        import mujoco
        import placo
    except ImportError as e:
        raise SystemExit(f"peers.py: {e}; install scripts/bench/requirements-peers.txt "
                         "(scripts/bench/peers.sh does)") from e
    from importlib.metadata import version

    one = open(args.urdf).read() if args.urdf else export_urdf()
    two = two_arm_urdf(one)
    tmp = pathlib.Path(tempfile.mkdtemp(prefix="unibidex-peers-"))
    (tmp / "xarm7.urdf").write_text(one)
    (tmp / "xarm7_bimanual.urdf").write_text(two)
    one_xml, two_xml = mujoco_xml(one), mujoco_xml(two)
    check_models(str(tmp / "xarm7.urdf"), two_xml, placo, mujoco)

    n, w = args.steps, args.warmup
    results = {}

    def record(name, arms, samples, err=None, solver=None):
        r = summary(samples)
        r["arms"] = arms
        r["includes"] = INCLUDES[name].format(solver=solver)
        if err is not None:
            r["final_tip_error_m"] = err
        results[name] = r
        print(f"{name:<8} median {r['median_ns']:>9.0f} ns   p99 {r['p99_ns']:>9.0f} ns",
              file=sys.stderr)

    record("empty", 0, time_steps(lambda k: None, n, w))
    s, e = placo_case(str(tmp / "xarm7.urdf"), [""], n, w, placo)
    record("placo-1", 1, s, e)
    s, e = placo_case(str(tmp / "xarm7_bimanual.urdf"), list(BASE_Y), n, w, placo)
    record("placo-2", 2, s, e)
    s, e = mink_case(one_xml, [""], n, w, args.mink_solver, mink, mujoco)
    record("mink-1", 1, s, e, args.mink_solver)
    s, e = mink_case(two_xml, list(BASE_Y), n, w, args.mink_solver, mink, mujoco)
    record("mink-2", 2, s, e, args.mink_solver)

    return {
        "peers": results,
        "versions": {p: version(p) for p in
                     ("placo", "mink", "mujoco", args.mink_solver, "qpsolvers", "numpy")},
        "python": platform.python_version(),
        "steps": n,
        "warmup": w,
        "loadavg": os.getloadavg(),
    }


# ---------------------------------------------------------------------------------------------
# Table


UNIBIDEX_ROWS = [
    # (label, where in `unibidex bench --json`, what the step includes)
    ("unibidex, VR input", ("controllers", "unibidex"),
     "preprocessing, retargeting, FK + Jacobian, DLS (Eq. 1), null space to the nearest of "
     "10 Q_ref pairs, joint/velocity/acceleration limits, inter-arm capsule distance, PD"),
    ("unibidex, leader input", ("unibidex_lf",),
     "as above plus the joint-matching term (a second factorisation)"),
    ("naive-vr", ("controllers", "naive-vr"),
     "as above without joint matching, null space or Q_ref: DLS to the target, limits, PD"),
]
PEER_ROWS = [
    ("placo-1", "placo"), ("placo-2", "placo"),
    ("mink-1", "mink"), ("mink-2", "mink"), ("empty", "Python empty timed loop"),
]


def fmt(values: list) -> str:
    m = statistics.median(values)
    s = f"{m / 1000:.2f} µs" if m >= 1000 else f"{m:.0f} ns"  # brackets below in µs or ns
    if len(values) > 1:
        lo, hi = min(values), max(values)
        if hi >= 1000:
            s += f" [{lo / 1000:.2f}–{hi / 1000:.2f}]"
        else:
            s += f" [{lo:.0f}–{hi:.0f}]"
    return s


def table(args):
    us = [json.load(open(f)) for f in args.unibidex]
    ps = [json.load(open(f)) for f in args.peers]
    print("| method | arms | median | p99 | the step includes |")
    print("|---|---:|---:|---:|---|")
    for label, keys, includes in UNIBIDEX_ROWS:
        rows = []
        for u in us:
            v = u
            for k in keys:
                v = v.get(k, {}) if isinstance(v, dict) else {}
            if v:
                rows.append(v)
        if rows:
            print(f"| {label} (Rust, in-process) | 2 | {fmt([r['median_ns'] for r in rows])} | "
                  f"{fmt([r['p99_ns'] for r in rows])} | {includes} |")
    for key, lib in PEER_ROWS:
        rows = [p["peers"][key] for p in ps if key in p["peers"]]
        if not rows:
            continue
        label = lib if key == "empty" else f"{lib} {ps[0]['versions'][lib]} via Python"
        arms = rows[0]["arms"] or "–"
        print(f"| {label} | {arms} | {fmt([r['median_ns'] for r in rows])} | "
              f"{fmt([r['p99_ns'] for r in rows])} | {rows[0]['includes']} |")
    if ps:
        emp = [p["peers"]["empty"]["median_ns"] for p in ps]
        net = []
        for key, lib in PEER_ROWS[:-1]:
            vals = [p["peers"][key]["median_ns"] - p["peers"]["empty"]["median_ns"]
                    for p in ps if key in p["peers"]]
            if vals:
                arms = ps[0]["peers"][key]["arms"]
                net.append(f"{lib}, {arms} arm{'s' if arms > 1 else ''}: {fmt(vals)}")
        print()
        print("Medians net of the empty timed loop (median minus empty-loop median, per run): "
              + "; ".join(net) + ".")
        print()
        timer = statistics.median([u.get("timer_overhead_ns", 0) for u in us]) if us else 0
        runs = f"Runs: {len(ps)}; brackets: range over the runs. " if len(ps) > 1 else ""
        versions = ", ".join(f"{k} {v}" for k, v in ps[0]["versions"].items())
        print(f"Python figures include the timed loop itself (empty-loop median "
              f"{statistics.median(emp):.0f} ns) and the binding calls; the Rust figures "
              f"include one Instant pair (~{timer:.0f} ns). {runs}"
              f"Versions: {versions}, Python {ps[0]['python']}.")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="cmd")
    b = sub.add_parser("bench", help="time the peers")
    b.add_argument("--json", action="store_true", help="print the results as one JSON object")
    b.add_argument("--urdf", help="one-arm URDF (default: exported with $UNIBIDEX_BIN)")
    b.add_argument("--steps", type=int, default=5000, help="timed steps per case")
    b.add_argument("--warmup", type=int, default=500, help="untimed steps before")
    b.add_argument("--mink-solver", default="daqp", help="qpsolvers backend for mink")
    t = sub.add_parser("table", help="one Markdown table from saved JSON results")
    t.add_argument("--unibidex", nargs="*", default=[], help="`unibidex bench --json` outputs")
    t.add_argument("--peers", nargs="*", default=[], help="`peers.py bench --json` outputs")
    args = ap.parse_args(sys.argv[1:] or ["bench"])
    if args.cmd == "table":
        table(args)
        return
    r = bench(args)
    if args.json:
        print(json.dumps(r))


if __name__ == "__main__":
    main()
