"""Times Pinocchio (PyPI `pin`) through Python on the built-in xArm-7, for comparison with
`cargo bench -p unibidex-model`.

Usage: python tests/python/bench_model_pinocchio.py [URDF]   (default: exports the built-in
xArm-7 with `unibidex model urdf`). Prints the median time per call of each algorithm.
"""

import os
import pathlib
import statistics
import subprocess
import sys
import tempfile
import time

import numpy as np
import pinocchio as pin

ROOT = pathlib.Path(__file__).resolve().parents[2]


def urdf_path() -> str:
    if len(sys.argv) > 1:
        return sys.argv[1]
    binary = os.environ.get("UNIBIDEX_BIN", str(ROOT / "target" / "debug" / "unibidex"))
    text = subprocess.run([binary, "model", "urdf", "--robot", "xarm7"], check=True,
                          capture_output=True, text=True).stdout
    f = tempfile.NamedTemporaryFile("w", suffix=".urdf", delete=False)
    f.write(text)
    f.close()
    return f.name


def median_ns(fn, qs, calls=20000, repeats=9):
    samples = []
    n = len(qs)
    for _ in range(repeats):
        t0 = time.perf_counter_ns()
        for i in range(calls):
            fn(qs[i % n])
        samples.append((time.perf_counter_ns() - t0) / calls)
    return statistics.median(samples)


def main():
    model = pin.buildModelFromUrdf(urdf_path())
    data = model.createData()
    fid = model.getFrameId("link7")
    rng = np.random.default_rng(0)
    qs = [rng.uniform(-2, 2, model.nq) for _ in range(256)]
    lwa = pin.LOCAL_WORLD_ALIGNED
    results = {
        "forward_kinematics (framesForwardKinematics)": median_ns(
            lambda q: pin.framesForwardKinematics(model, data, q), qs),
        "fk_and_jacobian (computeFrameJacobian, LOCAL_WORLD_ALIGNED)": median_ns(
            lambda q: pin.computeFrameJacobian(model, data, q, fid, lwa), qs),
        "gravity (computeGeneralizedGravity)": median_ns(
            lambda q: pin.computeGeneralizedGravity(model, data, q), qs),
        "mass_matrix (crba)": median_ns(lambda q: pin.crba(model, data, q), qs),
        "python call overhead (empty lambda)": median_ns(lambda q: None, qs),
    }
    print(f"pinocchio {pin.__version__} through Python, xArm-7, median per call:")
    for k, v in results.items():
        print(f"  {k:<62} {v / 1000:.3f} us")


if __name__ == "__main__":
    main()
