"""The official xarm-python-sdk against `unibidex xarm-emulator`: linear moves with a blending
radius (`set_position(..., radius=R)`, queued with wait=False) round their corners without
stopping, and so do joint moves (`set_servo_angle(..., radius=R)`, the SDK's MoveArcJoint) in
joint space; a move that would blend across spaces (a joint move behind a line that still waits
to be blended, a line behind such a joint move) is refused (code 10).

Uses the `xarm_emulator` fixture of conftest.py (needs root for port 502, otherwise skipped).
"""

import math
import time

import pytest

from xarm_emulator import NEEDS_ROOT

pytestmark = NEEDS_ROOT

START_Q = [0.0, -0.5, 0.0, 0.7, 0.0, 1.2, 0.0]
RADIUS = 20.0
SPEED = 200.0
ACC = 2000.0
JSPEED = 1.0
JACC = 8.7


@pytest.fixture()
def arm(xarm_emulator):
    a = xarm_emulator.api()
    ready(a)
    assert a.set_servo_angle(angle=START_Q, speed=3.0, mvacc=20, is_radian=True, wait=True) == 0
    yield a
    ready(a)
    a.disconnect()


def ready(arm):
    assert arm.clean_error() in (0, 1, 2)
    assert arm.clean_warn() in (0, 1, 2)
    assert arm.motion_enable(True) == 0
    assert arm.set_mode(0) == 0
    assert arm.set_state(0) == 0
    time.sleep(0.05)


def position(arm):
    code, p = arm.get_position(is_radian=True)
    assert code == 0
    return p


def dist(a, b):
    return math.dist(a[:3], b[:3])


def test_a_three_point_sequence_with_a_radius_blends_its_corners_without_stopping(arm):
    p0 = position(arm)
    c1 = [p0[0] + 60.0, p0[1], p0[2]] + p0[3:]
    c2 = [c1[0], c1[1] + 60.0, c1[2]] + p0[3:]
    end = [c2[0] - 60.0, c2[1], c2[2]] + p0[3:]
    t0 = time.monotonic()
    for p in (c1, c2, end):
        code = arm.set_position(*p, speed=SPEED, mvacc=ACC, radius=RADIUS, is_radian=True, wait=False)
        assert code == 0
    samples = []
    while time.monotonic() - t0 < 4.0:
        code, state = arm.get_state()
        assert code == 0
        samples.append((time.monotonic(), position(arm), state))
        if state != 1:
            break
    # The final wait: the last move (no successor) stops at its target.
    assert arm.set_position(*end, speed=SPEED, mvacc=ACC, is_radian=True, wait=True) == 0
    assert dist(position(arm), end) < 0.05
    assert samples[-1][2] != 1, "still moving after 4 s"
    assert all(s == 1 for _, _, s in samples[:-1]), "the arm stood still between the segments"
    # 180 mm of path less the shortcuts at 200 mm/s with 0.1 s ramps: about 1 s.
    took = samples[-1][0] - t0
    assert 0.7 < took < 1.6, took
    # Within the radius of each corner but never through it (a parabolic blend of radius 20
    # passes 20·√2/4 ≈ 7 mm from a right-angled corner).
    for c in (c1, c2):
        nearest = min(dist(p, c) for _, p, _ in samples)
        assert 3.0 < nearest < RADIUS, (c, nearest)
    # Moving all the way: between leaving the start and arriving, every 60 ms window covers at
    # least 5 mm (a stop at a corner covers about 2 mm in its 60 ms).
    moving = [(t, p) for t, p, _ in samples if dist(p, p0) > 10.0 and dist(p, end) > 10.0]
    assert len(moving) > 20, len(moving)
    j = 0
    for i, (t, p) in enumerate(moving):
        while j < len(moving) and moving[j][0] < t + 0.06:
            j += 1
        if j == len(moving):
            break
        assert dist(moving[j][1], p) > 5.0, (t - t0, p)


def test_a_joint_move_behind_a_line_waiting_to_be_blended_is_refused(arm):
    p0 = position(arm)
    c1 = [p0[0] + 40.0, p0[1], p0[2]] + p0[3:]
    assert arm.set_position(*c1, speed=SPEED, mvacc=ACC, radius=RADIUS, is_radian=True, wait=False) == 0
    assert arm.set_servo_angle(angle=START_Q, speed=1.0, is_radian=True, wait=False) == 10
    # The line itself runs on and stops at its target.
    assert arm.set_position(*c1, speed=SPEED, mvacc=ACC, is_radian=True, wait=True) == 0
    assert dist(position(arm), c1) < 0.05


def joint_dist(a, b):
    return max(abs(x - y) for x, y in zip(a[:7], b[:7]))


def test_joint_moves_with_a_radius_blend_their_corners_without_stopping(arm):
    q1 = list(START_Q)
    q1[0] += 0.5
    q2 = list(q1)
    q2[1] += 0.4
    q3 = list(q2)
    q3[0] -= 0.5
    t0 = time.monotonic()
    for q in (q1, q2):
        code = arm.set_servo_angle(angle=q, speed=JSPEED, mvacc=JACC, radius=RADIUS, is_radian=True, wait=False)
        assert code == 0
    # The last move has no radius: it stops at its target.
    assert arm.set_servo_angle(angle=q3, speed=JSPEED, mvacc=JACC, is_radian=True, wait=False) == 0
    # The three moves joined into one blended path: one entry in the controller's queue.
    assert arm.get_cmdnum() == (0, 1)
    samples = []
    while time.monotonic() - t0 < 6.0:
        code, state = arm.get_state()
        assert code == 0
        code, q = arm.get_servo_angle(is_radian=True)
        assert code == 0
        samples.append((time.monotonic(), q[:7], state))
        if state != 1:
            break
    assert samples[-1][2] != 1, "still moving after 6 s"
    assert all(s == 1 for _, _, s in samples[:-1]), "the arm stood still between the moves"
    assert joint_dist(samples[-1][1], q3) < 1e-3, samples[-1][1]
    # One path at one speed: the commanded 1 rad/s, or lower where a blend's curvature would
    # exceed a joint's acceleration limit (here about 0.4 rad/s), started and stopped once.
    took = samples[-1][0] - t0
    assert 0.9 < took < 5.0, took
    # Past each corner, never through it (the blend leaves a segment where the TCP is 20 mm
    # from the corner: a few hundredths of a radian here).
    for c in (q1, q2):
        nearest = min(joint_dist(q, c) for _, q, _ in samples)
        assert 0.003 < nearest < 0.2, (c, nearest)
    # Moving all the way: between leaving the start and arriving, every 60 ms window covers at
    # least half of what the path's mean speed covers (a stop at a corner, at 8.7 rad/s², covers
    # under 0.008 rad in its 60 ms).
    moving = [(t, q) for t, q, _ in samples if joint_dist(q, START_Q) > 0.1 and joint_dist(q, q3) > 0.1]
    assert len(moving) > 20, len(moving)
    travel = sum(joint_dist(b, a) for (_, a), (_, b) in zip(moving, moving[1:]))
    mean = travel / (moving[-1][0] - moving[0][0])
    assert mean > 0.2, mean
    j = 0
    for t, q in moving:
        while j < len(moving) and moving[j][0] < t + 0.06:
            j += 1
        if j == len(moving):
            break
        covered = joint_dist(moving[j][1], q)
        assert covered > 0.5 * mean * (moving[j][0] - t), (t - t0, q, covered, mean)


def test_a_line_behind_a_joint_move_waiting_to_be_blended_is_refused(arm):
    q = list(START_Q)
    q[0] += 0.2
    assert arm.set_servo_angle(angle=q, speed=1.0, radius=10, is_radian=True, wait=False) == 0
    # Blending a joint move into a linear move (across spaces) is not emulated: refused while
    # the joint move runs.
    p = position(arm)
    assert arm.set_position(p[0] + 20, p[1], p[2], *p[3:], is_radian=True, wait=False) == 10
    # The joint move, last in the queue, stops at its target.
    time.sleep(0.3)
    while arm.get_state()[1] == 1:
        time.sleep(0.02)
    code, got = arm.get_servo_angle(is_radian=True)
    assert code == 0 and abs(got[0] - q[0]) < 1e-3
    # Once it has ended, the line runs.
    p = position(arm)
    assert arm.set_position(p[0] + 20, p[1], p[2], *p[3:], is_radian=True, wait=True) == 0
    assert abs(position(arm)[0] - (p[0] + 20)) < 0.05
