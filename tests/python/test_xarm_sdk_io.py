"""The official xarm-python-sdk against `unibidex xarm-emulator`: controller and tool GPIO,
per-joint enable and brakes, teach mode and trajectories, the task-feedback channel, standard
Modbus-TCP, and the refusal of a request the controller does not define.

Uses the `xarm_emulator` fixture of conftest.py (needs root for port 502, otherwise skipped).
"""

import math
import time
import uuid

import pytest
from xarm_emulator import NEEDS_ROOT

pytestmark = NEEDS_ROOT

START_Q = [0.0, -0.5, 0.0, 0.7, 0.0, 1.2, 0.0]


@pytest.fixture()
def arm(xarm_emulator):
    a = xarm_emulator.api()
    ready(a)
    yield a
    a.set_feedback_type(0)
    ready(a)
    a.disconnect()


def ready(arm, mode=0):
    assert arm.clean_error() in (0, 1, 2)
    assert arm.clean_warn() in (0, 1, 2)
    assert arm.motion_enable(True) == 0
    assert arm.set_mode(mode) == 0
    assert arm.set_state(0) == 0
    time.sleep(0.05)
    assert arm.get_state() in ((0, 1), (0, 2))


def until(pred, timeout=2.0):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if pred():
            return True
        time.sleep(0.02)
    return pred()


def test_controller_gpio_digital_analog_functions_and_state(arm):
    # Nothing is wired: the inputs read 1 (open), the analog inputs 0 V.
    assert arm.get_cgpio_digital() == (0, [1] * 8)
    assert arm.get_cgpio_analog() == (0, [0.0, 0.0])
    assert arm.set_cgpio_digital(2, 1) == 0
    assert arm.set_cgpio_digital(5, 1) == 0
    assert arm.set_cgpio_digital(5, 0) == 0
    assert arm.set_cgpio_analog(1, 3.6) == 0
    assert arm.set_cgpio_digital_output_function(7, 17) == 0  # 17: "is enabled"
    code, st = arm.get_cgpio_state()
    assert code == 0 and st[0] == 0 and st[1] == 0
    outputs = st[5]
    assert [outputs >> i & 1 for i in range(8)] == [0, 0, 1, 0, 0, 0, 0, 1]
    assert st[8] == pytest.approx(0.0) and st[9] == pytest.approx(3.6, abs=0.01)
    assert st[11][7] == 17 and st[11][0] == 255
    # An output function the controller does not have: warning 12, refused.
    assert arm.set_cgpio_digital_output_function(0, 99) != 0
    assert arm.get_err_warn_code()[1][1] == 12
    assert arm.clean_warn() in (0, 2)
    # A delayed output follows after its delay.
    assert arm.set_cgpio_digital(3, 1, delay_sec=0.3) == 0
    assert arm.get_cgpio_state()[1][5] >> 3 & 1 == 0
    assert until(lambda: arm.get_cgpio_state()[1][5] >> 3 & 1 == 1)
    for i in (2, 3):
        assert arm.set_cgpio_digital(i, 0) == 0
    assert arm.set_cgpio_digital_output_function(7, 255) == 0


def test_tool_gpio(arm):
    assert arm.get_tgpio_digital() == (0, [0, 0, 0, 0])
    assert arm.get_tgpio_analog() == (0, [0.0, 0.0])
    assert arm.set_tgpio_digital(0, 1) == 0
    assert arm.get_tgpio_output_digital() == (0, [1, 0, 0, 0, 0])
    assert arm.set_tgpio_digital(1, 1) == 0
    assert arm.set_tgpio_digital(0, 0) == 0
    assert arm.get_tgpio_output_digital() == (0, [0, 1, 0, 0, 0])
    assert arm.set_tgpio_digital(1, 0) == 0


def test_sync_output_waits_for_the_move_before_it(arm):
    assert arm.set_servo_angle(angle=START_Q, speed=3.0, mvacc=20, is_radian=True, wait=True) == 0
    q = list(START_Q)
    q[0] += 0.3
    assert arm.set_servo_angle(angle=q, speed=1.0, mvacc=10, is_radian=True, wait=False) == 0
    assert arm.set_cgpio_digital(4, 1) == 0  # sync (the default): queued behind the move
    assert arm.get_cgpio_state()[1][5] >> 4 & 1 == 0
    assert until(lambda: arm.get_state()[1] != 1, timeout=3)
    assert until(lambda: arm.get_cgpio_state()[1][5] >> 4 & 1 == 1)
    assert arm.set_cgpio_digital(4, 0) == 0


def test_detach_and_attach_one_joint(arm, xarm_emulator):
    assert until(lambda: arm.motor_enable_states[:7] == [1] * 7)
    assert arm.set_servo_detach(servo_id=2) == 0
    # The joint's servo is off, its brake released: the arm is not ready to move.
    assert until(lambda: arm.motor_enable_states[:7] == [1, 0, 1, 1, 1, 1, 1])
    assert arm.motor_brake_states[:7] == [1] * 7
    assert arm.get_state() == (0, 5)
    assert arm.set_servo_angle(angle=START_Q, speed=1.0, is_radian=True, wait=False) != 0
    # One joint's motion enable off: its brake holds it.
    assert arm.motion_enable(False, servo_id=3) == 0
    assert until(lambda: arm.motor_brake_states[:7] == [1, 1, 0, 1, 1, 1, 1])
    assert arm.set_servo_attach(servo_id=2) == 0
    assert arm.motion_enable(True, servo_id=3) == 0
    assert arm.set_state(0) == 0
    assert until(lambda: arm.motor_enable_states[:7] == [1] * 7)
    assert arm.get_state()[1] in (1, 2)


def test_teach_mode_record_save_load_and_playback(arm):
    assert arm.set_servo_angle(angle=START_Q, speed=3.0, mvacc=20, is_radian=True, wait=True) == 0
    # Recording is emulated in teach mode only.
    assert arm.start_record_trajectory() == 10
    assert arm.set_mode(2) == 0 and arm.set_state(0) == 0
    assert until(lambda: arm.mode == 2)
    assert arm.start_record_trajectory() == 0
    time.sleep(0.3)
    assert arm.stop_record_trajectory() == 0
    name = f"test-{uuid.uuid4().hex[:8]}"
    assert arm.save_record_trajectory(name, wait=True) == 0
    assert arm.get_trajectory_rw_status() == (0, 5)
    assert arm.load_trajectory(f"no-such-{name}", wait=True) != 0
    assert arm.get_trajectory_rw_status() == (0, 3)
    # Somewhere else in mode 0, then the playback brings the arm back to where it recorded.
    ready(arm)
    away = list(START_Q)
    away[0] += 0.4
    assert arm.set_servo_angle(angle=away, speed=3.0, mvacc=20, is_radian=True, wait=True) == 0
    assert arm.load_trajectory(name, wait=True) == 0
    assert arm.get_trajectory_rw_status() == (0, 2)
    assert arm.playback_trajectory(times=1, wait=True, double_speed=2) == 0
    code, q = arm.get_servo_angle(is_radian=True)
    assert all(abs(a - b) < 1e-3 for a, b in zip(q, START_Q)), q


def test_feedback_channel_reports_the_motion_tasks(arm):
    events = []
    arm.register_feedback_callback(lambda data: events.append((data[8], data[9], data[12])))
    try:
        assert arm.set_feedback_type(2) == 0  # motion finish
        assert arm.set_servo_angle(angle=START_Q, speed=3.0, mvacc=20, is_radian=True, wait=False) == 0
        pose = [300.0, 0.0, 250.0, math.pi, 0.0, 0.0]
        assert arm.set_position(*pose, speed=200, mvacc=2000, is_radian=True, wait=False) == 0
        assert until(lambda: len(events) >= 2, timeout=5)
        # Type 2 (finish), the register of each move (23 joint, 21 line), code 0 (success).
        assert events[:2] == [(2, 23, 0), (2, 21, 0)]
        # A stop discards what is queued: code 2.
        events.clear()
        assert arm.set_position(x=50, relative=True, speed=20, wait=False) == 0
        time.sleep(0.1)
        assert arm.set_state(4) == 0
        assert until(lambda: events == [(2, 83, 2)]), events  # 83: the relative move
    finally:
        arm.release_feedback_callback()


def test_standard_modbus_tcp_reads_the_same_gpio_and_pose(arm):
    assert arm.write_multiple_coil_bits(0x00, [1, 0, 1, 0]) == 0
    assert arm.read_coil_bits(0x00, 4) == (0, [1, 0, 1, 0])
    assert arm.get_cgpio_state()[1][5] & 0b111 == 0b101
    assert arm.read_input_bits(0x00, 8) == (0, [1] * 8)
    code, regs = arm.read_input_registers(0x40, 6, is_signed=True)
    assert code == 0
    code, p = arm.get_position(is_radian=False)
    for got, want in zip(regs, p):
        assert abs(got / 10 - want) < 0.11 or abs(abs(got / 10 - want) - 360) < 0.11, (regs, p)
    # A reserved address: exception 2, which the SDK reports as 0x80 + 2.
    assert arm.read_input_bits(0x30, 1)[0] == 0x82
    assert arm.write_multiple_coil_bits(0x00, [0, 0, 0, 0]) == 0


def test_a_register_the_controller_does_not_define_is_refused_with_a_log_line(arm, xarm_emulator):
    # Register 20 is not in the controller's list: the reply carries the "invalid" status
    # (SDK code 10), never plain success, warning 13 is raised, and the log names it.
    ret = arm._arm.arm_cmd.get_nu8(20, 1)
    assert ret[0] == 10
    assert arm.get_err_warn_code()[1][1] == 13
    assert until(lambda: "reg=20" in xarm_emulator.log() and "no such register" in xarm_emulator.log())
