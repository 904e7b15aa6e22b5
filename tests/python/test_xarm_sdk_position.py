"""The official xarm-python-sdk against `unibidex xarm-emulator`: Cartesian moves of mode 0
(`set_position` absolute and relative, `set_tool_position`), the kinematics services, TCP offset
and load, reduced mode and the rich report's motion limits, checked against the robot's facts.

Uses the `xarm_emulator` fixture of conftest.py (one emulator per loopback address, at the
real ports; needs root for port 502, otherwise skipped).
"""

import math
import time

import pytest

from xarm_emulator import NEEDS_ROOT, G_AT_ZERO

pytestmark = NEEDS_ROOT

# The xArm-7's flange at q = 0 (fact sheet): (206, 0, 120.5) mm, tool z pointing down.
ZERO_POSE = [206.0, 0.0, 120.5, math.pi, 0.0, 0.0]
START_Q = [0.0, -0.5, 0.0, 0.7, 0.0, 1.2, 0.0]


@pytest.fixture()
def arm(xarm_emulator):
    a = xarm_emulator.api()
    ready(a)
    yield a
    ready(a)
    a.set_tcp_offset([0] * 6, is_radian=True)
    a.set_tcp_load(0, [0, 0, 0])
    a.set_reduced_mode(False)
    a.disconnect()


def ready(arm):
    # Each clean call reports the code the other one has not cleared yet (1 error, 2 warning).
    assert arm.clean_error() in (0, 1, 2)
    assert arm.clean_warn() in (0, 1, 2)
    assert arm.get_err_warn_code() == (0, [0, 0])
    assert arm.motion_enable(True) == 0
    assert arm.set_mode(0) == 0
    assert arm.set_state(0) == 0
    time.sleep(0.05)
    code, state = arm.get_state()
    assert code == 0 and state in (1, 2), state


def angle_diff(a, b):
    return abs((a - b + math.pi) % (2 * math.pi) - math.pi)


def assert_pose(got, want, mm=0.05, rad=1e-3):
    for i in range(3):
        assert abs(got[i] - want[i]) < mm, (got, want)
    for i in range(3, 6):
        assert angle_diff(got[i], want[i]) < rad, (got, want)


def pose(arm):
    code, p = arm.get_position(is_radian=True)
    assert code == 0
    return p


def test_set_position_runs_a_straight_line_and_wait_lasts_the_move(arm):
    assert arm.set_servo_angle(angle=START_Q, speed=3.0, mvacc=20, is_radian=True, wait=True) == 0
    start = pose(arm)
    target = [300.0, 60.0, 200.0, math.pi, 0.0, 0.0]
    dist = math.dist(start[:3], target[:3])
    speed, acc = 200.0, 2000.0
    expected = dist / speed + speed / acc
    # Without waiting: the arm reports moving, and every point is on the segment.
    assert arm.set_position(*target, speed=speed, mvacc=acc, is_radian=True, wait=False) == 0
    assert arm.get_state() == (0, 1)
    off_line = 0.0
    while arm.get_state()[1] == 1:
        p = pose(arm)[:3]
        # Distance of p from the line through start and target.
        d = [t - s for s, t in zip(start, target[:3])]
        v = [x - s for s, x in zip(start, p)]
        along = sum(a * b for a, b in zip(v, d)) / (dist * dist)
        closest = [s + along * e for s, e in zip(start, d)]
        off_line = max(off_line, math.dist(p, closest))
        time.sleep(0.01)
    assert off_line < 0.2, off_line
    assert_pose(pose(arm), target)
    # With wait=True the call lasts the move (and returns at rest, at the target).
    back = start
    t0 = time.monotonic()
    assert arm.set_position(*back, speed=speed, mvacc=acc, is_radian=True, wait=True) == 0
    elapsed = time.monotonic() - t0
    assert expected - 0.05 <= elapsed <= expected + 1.0, (elapsed, expected)
    assert arm.get_state() == (0, 2)
    assert_pose(pose(arm), back)


def test_relative_and_tool_moves(arm):
    start = pose(arm)
    assert arm.set_position(x=20, y=-30, z=10, relative=True, speed=300, wait=True) == 0
    moved = pose(arm)
    assert_pose(moved, [start[0] + 20, start[1] - 30, start[2] + 10] + start[3:])
    # The tool z axis points down (roll 180°): +z in the tool frame is −z in the base frame.
    if angle_diff(moved[3], math.pi) < 0.05 and abs(moved[4]) < 0.05:
        assert arm.set_tool_position(z=25, speed=300, wait=True) == 0
        assert_pose(pose(arm), [moved[0], moved[1], moved[2] - 25] + moved[3:], mm=0.5, rad=0.01)
    # A relative joint move: the controller adds the offsets (register 83, is_joint_motion).
    code, q0 = arm.get_servo_angle(is_radian=True)
    offs = [0.1, 0, -0.05, 0, 0, 0.1, 0]
    assert arm.set_servo_angle(angle=offs, relative=True, speed=2.0, is_radian=True, wait=True) == 0
    code, q = arm.get_servo_angle(is_radian=True)
    for a, b, o in zip(q, q0, offs):
        assert abs(a - (b + o)) < 1e-4, (q, q0)


def test_forward_and_inverse_kinematics_round_trip(arm):
    code, p = arm.get_forward_kinematics([0.0] * 7, input_is_radian=True, return_is_radian=True)
    assert code == 0
    assert_pose(p, ZERO_POSE, mm=0.01, rad=1e-4)
    q = [0.3, -0.2, 0.1, 1.0, -0.2, 1.1, 0.4]
    code, p = arm.get_forward_kinematics(q, input_is_radian=True, return_is_radian=True)
    assert code == 0
    code, q_ik = arm.get_inverse_kinematics(p, input_is_radian=True, return_is_radian=True)
    assert code == 0 and len(q_ik) == 7
    code, p_back = arm.get_forward_kinematics(q_ik, input_is_radian=True, return_is_radian=True)
    assert code == 0
    assert_pose(p_back, p, mm=0.01, rad=1e-4)
    # FK agrees with the pose the controller reports at those angles.
    assert arm.set_servo_angle(angle=q, speed=3.0, mvacc=20, is_radian=True, wait=True) == 0
    assert_pose(pose(arm), p, mm=0.01, rad=1e-4)


def test_out_of_reach_is_refused_with_the_kinematic_error(arm):
    before = pose(arm)
    far = [1500.0, 0.0, 200.0, math.pi, 0.0, 0.0]
    # Error 21 (kinematic): the SDK reports code 1 and the arm does not move.
    assert arm.set_position(*far, speed=100, is_radian=True, wait=True) == 1
    code, (err, warn) = arm.get_err_warn_code()
    assert code == 0 and err == 21
    assert_pose(pose(arm), before, mm=1e-3, rad=1e-5)
    ready(arm)
    # The IK service has no solution: warning 14 and a refusal (never zeros as a solution).
    code, q = arm.get_inverse_kinematics(far, input_is_radian=True, return_is_radian=True)
    assert code != 0 and q == []
    code, (err, warn) = arm.get_err_warn_code()
    assert warn == 14


def test_tcp_offset_moves_the_reported_pose_and_load_the_torques(arm):
    assert arm.move_gohome(speed=3.0, mvacc=20, is_radian=True, wait=True) == 0
    assert_pose(pose(arm), ZERO_POSE, mm=0.01, rad=1e-4)
    assert arm.set_tcp_offset([0, 0, 100, 0, 0, 0], is_radian=True) == 0
    # The offset is along the flange z axis, which points down at q = 0.
    assert_pose(pose(arm), [206.0, 0.0, 20.5, math.pi, 0.0, 0.0], mm=0.01, rad=1e-4)
    code, p = arm.get_forward_kinematics([0.0] * 7, input_is_radian=True, return_is_radian=True)
    assert_pose(p, [206.0, 0.0, 20.5, math.pi, 0.0, 0.0], mm=0.01, rad=1e-4)
    deadline = time.monotonic() + 2
    while arm.tcp_offset[2] != pytest.approx(100.0) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert arm.tcp_offset[:3] == pytest.approx([0, 0, 100])
    # 1 kg, 50 mm beyond the flange: at q = 0 it hangs 206 mm from the J2 axis, so J2 carries
    # 1 kg · 9.81 m/s² · 0.206 m = 2.02 N·m more.
    code, tau0 = arm.get_joints_torque()
    assert code == 0 and tau0[1] == pytest.approx(G_AT_ZERO[1], abs=0.01)
    assert arm.set_tcp_load(1.0, [0, 0, 50]) == 0
    code, tau = arm.get_joints_torque()
    assert abs(abs(tau[1] - tau0[1]) - 9.81 * 0.206) < 0.02, (tau0, tau)
    deadline = time.monotonic() + 2
    while arm.tcp_load[0] != 1.0 and time.monotonic() < deadline:
        time.sleep(0.05)
    assert arm.tcp_load == [1.0, [0.0, 0.0, 50.0]]


def test_reduced_mode_caps_the_tcp_speed_and_the_report_has_the_limits(arm):
    assert arm.tcp_speed_limit == pytest.approx([0.1, 1000])
    assert arm.tcp_acc_limit == pytest.approx([1.0, 50000])
    assert arm.tcp_jerk == pytest.approx(1000)
    assert arm.set_servo_angle(angle=START_Q, speed=3.0, mvacc=20, is_radian=True, wait=True) == 0
    assert arm.set_reduced_max_tcp_speed(50) == 0
    assert arm.set_reduced_mode(True) == 0
    assert arm.get_reduced_mode() == (0, 1)
    code, states = arm.get_reduced_states(is_radian=True)
    assert code == 0 and states[0] == 1 and states[2] == pytest.approx(50)
    t0 = time.monotonic()
    # 30 mm asked at 500 mm/s, run at 50 mm/s: at least 0.6 s.
    assert arm.set_position(x=30, relative=True, speed=500, mvacc=5000, wait=True) == 0
    assert time.monotonic() - t0 > 0.6
    assert arm.set_reduced_mode(False) == 0


def test_cartesian_velocity_moves_the_tcp_along_the_commanded_direction(arm):
    assert arm.set_servo_angle(angle=START_Q, speed=3.0, mvacc=20, is_radian=True, wait=True) == 0
    start = pose(arm)
    assert arm.set_mode(5) == 0 and arm.set_state(0) == 0
    time.sleep(0.1)
    # 50 mm/s along y for 0.4 s (the duration stops it): 20 mm, x and z unchanged.
    assert arm.vc_set_cartesian_velocity([0, 50, 0, 0, 0, 0], duration=0.4) == 0
    time.sleep(0.8)
    end = pose(arm)
    assert abs(end[1] - start[1] - 20.0) < 1.5, (start, end)
    assert abs(end[0] - start[0]) < 0.5 and abs(end[2] - start[2]) < 0.5, (start, end)
    assert arm.set_mode(0) == 0 and arm.set_state(0) == 0
