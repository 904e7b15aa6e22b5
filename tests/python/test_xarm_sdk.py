"""The official xarm-python-sdk (PyPI) drives `unibidex xarm-emulator` as it would a real controller.

The SDK hard-codes the controller ports (502, 30000-30003; its report parser even selects the
frame layout by port number), so each emulator binds its own loopback address (127.0.0.x) at the
real port numbers. Port 502 needs root (as in CI); without it these tests are skipped.
"""

import math
import subprocess
import time

import pytest
from xarm_emulator import NEEDS_ROOT, BIN, G_AT_ZERO, Emulator

pytestmark = NEEDS_ROOT


@pytest.fixture()
def arm(xarm_emulator):
    a = xarm_emulator.api()
    yield a
    a.disconnect()


def start_servo(arm, mode=1):
    assert arm.clean_error() == 0
    assert arm.clean_warn() == 0
    assert arm.motion_enable(True) == 0
    assert arm.set_mode(mode) == 0
    assert arm.set_state(0) == 0
    time.sleep(0.05)
    code, state = arm.get_state()
    assert code == 0 and state in (1, 2), state


def test_identity_and_protocol(arm):
    assert arm.version_number == (2, 6, 0)
    assert arm.axis == 7 and arm.device_type == 7
    # The SDK switched to protocol id 3 once its report thread ran (firmware >= 1.8.6).
    time.sleep(0.1)
    assert arm._arm.arm_cmd.get_protocol_identifier() == 3
    code, (err, warn) = arm.get_err_warn_code()
    assert code == 0


def test_servo_stream_moves_the_arm_as_commanded(arm, xarm_emulator):
    start_servo(arm, 1)
    code, q0 = arm.get_servo_angle(is_radian=True)
    assert code == 0
    n, rate = 300, 200.0
    target = list(q0)
    t0 = time.monotonic()
    for i in range(1, n + 1):
        target = list(q0)
        target[0] = q0[0] + 0.30 * i / n
        target[1] = q0[1] - 0.20 * i / n
        target[5] = q0[5] + 0.10 * math.sin(math.pi * i / n)
        assert arm.set_servo_angle_j(target, is_radian=True) == 0
        time.sleep(max(0.0, t0 + i / rate - time.monotonic()))
    elapsed = time.monotonic() - t0
    assert 100 <= n / elapsed <= 250, n / elapsed
    time.sleep(0.2)
    code, q = arm.get_servo_angle(is_radian=True)
    assert code == 0
    for a, b in zip(q, target):
        assert abs(a - b) < 1e-4, (q, target)
    # Our own status tool sees the same joints.
    st = xarm_emulator.status()
    for a, b in zip(st["q"], target):
        assert abs(a - b) < 1e-4
    # The report stream (30002, the SDK default) carries the same joints, state and mode.
    time.sleep(0.3)
    for a, b in zip(arm.angles, target):
        assert abs(a - b) < 1e-4
    assert arm.mode == 1


def test_joint_torques_match_the_gravity_reference():
    e = Emulator(initial_q=[0.0] * 7)
    try:
        a = e.api()
        code, tau = a.get_joints_torque()
        assert code == 0
        for got, want in zip(tau, G_AT_ZERO):
            assert abs(got - want) < 2e-3, (tau, G_AT_ZERO)
        # Reported torque flips to current with set_report_tau_or_i(1).
        assert a.set_report_tau_or_i(1) == 0
        code, cur = a.get_joints_torque()
        assert code == 0 and abs(cur[1]) < abs(tau[1])
        a.disconnect()
    finally:
        e.close()


def test_joint_velocity_with_duration_deadman(arm):
    start_servo(arm, 4)
    code, q0 = arm.get_servo_angle(is_radian=True)
    speeds = [0.2, 0.0, -0.1, 0.0, 0.0, 0.0, 0.0]
    assert arm.vc_set_joint_velocity(speeds, is_radian=True, duration=0.5) == 0
    time.sleep(1.0)
    code, q1 = arm.get_servo_angle(is_radian=True)
    time.sleep(0.2)
    code, q2 = arm.get_servo_angle(is_radian=True)
    # 0.5 s at the commanded speed (minus the 20 rad/s² ramps), then the deadman stopped it.
    assert abs((q1[0] - q0[0]) - 0.1) < 0.005, (q0, q1)
    assert abs((q1[2] - q0[2]) + 0.05) < 0.005
    assert q2 == q1


def test_too_large_servo_step_is_a_controller_error(arm):
    start_servo(arm, 1)
    code, q = arm.get_servo_angle(is_radian=True)
    far = list(q)
    far[2] += 0.6
    assert arm.set_servo_angle_j(far, is_radian=True) == 1  # status 0x40: controller error
    code, (err, warn) = arm.get_err_warn_code()
    assert err == 24
    # The arm refuses to move until the error is cleared and the state restarted.
    assert arm.set_servo_angle_j(q, is_radian=True) != 0
    start_servo(arm, 1)
    assert arm.get_err_warn_code()[1][0] == 0
    assert arm.set_servo_angle_j(q, is_radian=True) == 0


def test_gripper_through_the_rs485_proxy(arm):
    start_servo(arm, 1)
    assert arm.set_gripper_enable(True) == 0
    assert arm.set_gripper_mode(0) == 0
    assert arm.set_gripper_speed(3000) == 0
    assert arm.set_gripper_position(300, wait=True, timeout=5) == 0
    code, pos = arm.get_gripper_position()
    assert code == 0 and abs(pos - 300) <= 1


def test_real_and_normal_report_streams(xarm_emulator):
    for report_type in ("real", "normal"):
        a = xarm_emulator.api(report_type=report_type)
        time.sleep(0.5)
        code, q = a.get_servo_angle(is_radian=True)
        for x, y in zip(a.angles, q):
            assert abs(x - y) < 1e-4
        assert a.state in (1, 2, 4, 5)
        a.disconnect()


def test_emergency_stop(arm):
    start_servo(arm, 1)
    arm.emergency_stop()
    code, state = arm.get_state()
    assert code == 0 and state == 4
    code, q = arm.get_servo_angle(is_radian=True)
    assert arm.set_servo_angle_j(q, is_radian=True) == 9  # not ready to move


def test_joint_limit_violation_in_velocity_mode(arm):
    start_servo(arm, 4)
    # J4 (index 3) runs into its lower limit (-0.19198 rad) at 1 rad/s.
    speeds = [0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0]
    assert arm.vc_set_joint_velocity(speeds, is_radian=True, duration=3.0) == 0
    time.sleep(1.5)
    code, (err, warn) = arm.get_err_warn_code()
    assert err == 23, err
    code, q = arm.get_servo_angle(is_radian=True)
    assert abs(q[3] - (-0.19198)) < 1e-4
    code, state = arm.get_state()
    assert state == 4
    # Recover and move away from the limit.
    start_servo(arm, 4)
    assert arm.vc_set_joint_velocity([0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0], is_radian=True, duration=0.5) == 0
    time.sleep(0.7)
    assert arm.get_servo_angle(is_radian=True)[1][3] > 0.2


def test_cli_estop_and_rtt_against_the_sdk_view(arm, xarm_emulator):
    start_servo(arm, 1)
    port = xarm_emulator.listening["command"].rsplit(":", 1)[1]
    out = subprocess.run(
        [str(BIN), "xarm", "rtt", "--ip", xarm_emulator.ip, "--port", port, "--count", "200"],
        capture_output=True, text=True, check=True, timeout=30,
    ).stdout
    assert "200 round trips" in out and "p99" in out, out
    subprocess.run(
        [str(BIN), "xarm", "estop", "--ip", xarm_emulator.ip, "--port", port],
        capture_output=True, text=True, check=True, timeout=10,
    )
    code, state = arm.get_state()
    assert code == 0 and state == 4
    st = xarm_emulator.status()
    assert st["state"] == 4 and st["error_code"] == 0
