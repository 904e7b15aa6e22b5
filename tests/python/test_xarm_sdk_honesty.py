"""The official xarm-python-sdk against `unibidex xarm-emulator`: what the emulator does not
emulate is refused with a code the SDK reports (never 0), and position control in mode 0
(`set_servo_angle`, `move_gohome`) really moves the arm, with `wait=True` returning only after
the motion. Cartesian moves and the services are in test_xarm_sdk_position.py.

Uses the `xarm_emulator` fixture of conftest.py (one emulator per loopback address, at the
real ports; needs root for port 502, otherwise skipped).
"""

import math
import time

import pytest
from xarm_emulator import NEEDS_ROOT


pytestmark = NEEDS_ROOT

INVALID = 10  # XCONF.UxbusState.INVALID: status bit 0x08, "result invalid"


@pytest.fixture()
def arm(xarm_emulator):
    a = xarm_emulator.api()
    yield a
    a.disconnect()


def ready(arm, mode):
    assert arm.clean_error() == 0
    assert arm.clean_warn() == 0
    assert arm.motion_enable(True) == 0
    assert arm.set_mode(mode) == 0
    assert arm.set_state(0) == 0
    time.sleep(0.05)
    code, state = arm.get_state()
    assert code == 0 and state in (1, 2), state


def test_requests_not_emulated_are_refused_not_acknowledged(arm):
    ready(arm, 0)
    pose = [300.0, 0.0, 300.0, math.pi, 0.0, 0.0]
    refused = {
        "set_collision_sensitivity": lambda: arm.set_collision_sensitivity(3),
        "set_world_offset": lambda: arm.set_world_offset([0, 0, 10, 0, 0, 0]),
        # Recording is emulated in teach mode (mode 2) only.
        "start_record_trajectory (mode 0)": lambda: arm.start_record_trajectory(),
        "config_cgpio_reset_when_stop": lambda: arm.config_cgpio_reset_when_stop(True),
        "set_self_collision_detection": lambda: arm.set_self_collision_detection(True),
        "set_position (check only)": lambda: arm.set_position(
            *pose, speed=50, wait=False, only_check_type=1
        ),
    }
    for name, call in refused.items():
        code = call()
        assert code != 0, f"{name} answered 0 but is not emulated"
        assert code == INVALID, (name, code)
    # Nothing of the above changed the arm: still mode 0, no error.
    time.sleep(0.1)
    assert arm.mode == 0
    code, (err, warn) = arm.get_err_warn_code()
    assert code == 0 and err == 0


def test_set_servo_angle_moves_and_wait_returns_after_the_motion(arm):
    ready(arm, 0)
    code, q0 = arm.get_servo_angle(is_radian=True)
    assert code == 0
    target = list(q0)
    target[0] += 0.6
    target[2] -= 0.3
    speed, acc = 0.6, 3.0
    # Synchronised trapezoid on the farthest joint (0.6 rad): 0.2 s ramps, 1.2 s in all.
    expected = 0.6 / speed + speed / acc
    t0 = time.monotonic()
    code = arm.set_servo_angle(angle=target, speed=speed, mvacc=acc, is_radian=True, wait=True)
    elapsed = time.monotonic() - t0
    assert code == 0
    # wait=True polls the state every 50 ms and returns after two polls at rest.
    assert expected - 0.05 <= elapsed <= expected + 1.5, (elapsed, expected)
    code, q = arm.get_servo_angle(is_radian=True)
    for a, b in zip(q, target):
        assert abs(a - b) < 1e-4, (q, target)
    code, state = arm.get_state()
    assert code == 0 and state == 2


def test_without_wait_the_arm_reports_moving_then_ready(arm):
    ready(arm, 0)
    code, q0 = arm.get_servo_angle(is_radian=True)
    target = list(q0)
    target[5] -= 0.4
    t0 = time.monotonic()
    assert arm.set_servo_angle(angle=target, speed=0.8, mvacc=4.0, is_radian=True, wait=False) == 0
    assert time.monotonic() - t0 < 0.3
    code, state = arm.get_state()
    assert code == 0 and state == 1
    code, q_mid = arm.get_servo_angle(is_radian=True)
    assert q0[5] - 0.4 < q_mid[5] < q0[5] + 1e-6
    deadline = time.monotonic() + 5
    while arm.get_state()[1] == 1 and time.monotonic() < deadline:
        time.sleep(0.02)
    assert arm.get_state()[1] == 2
    assert abs(arm.get_servo_angle(is_radian=True)[1][5] - target[5]) < 1e-4


def test_move_gohome_reaches_zero(arm):
    ready(arm, 0)
    assert arm.move_gohome(speed=1.5, mvacc=10.0, is_radian=True, wait=True) == 0
    code, q = arm.get_servo_angle(is_radian=True)
    assert code == 0 and max(abs(v) for v in q) < 1e-4, q


def test_joint_limits_are_refused(arm, xarm_emulator):
    ready(arm, 0)
    code, q0 = arm.get_servo_angle(is_radian=True)
    beyond = list(q0)
    beyond[3] = -0.5  # J4 lower limit -0.19198 rad
    # The SDK's own range check refuses before sending (-8, out of range)...
    assert arm.set_servo_angle(angle=beyond, speed=0.5, is_radian=True, wait=True) == -8
    # ...and the controller answers its limit check: outside.
    code, limit = arm.is_joint_limit(beyond, is_radian=True)
    assert code == 0 and limit is True
    code, limit = arm.is_joint_limit(q0, is_radian=True)
    assert code == 0 and limit is False
    code, q = arm.get_servo_angle(is_radian=True)
    assert q == q0
