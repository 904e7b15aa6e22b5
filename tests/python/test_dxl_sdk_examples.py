"""The requests of ROBOTIS' DynamixelSDK protocol 2.0 examples, asserted against `unibidex
dxl-emulator` through the official `dynamixel-sdk` (PyPI) at CI speed.

The vendor examples themselves stay out of the repository (`scripts/dxl_vendor_examples.py`
runs them from a checkout); this file covers the same requests with assertions on what the
servos do: indirect data mirrors its targets, Fast Sync Read and Fast Bulk Read return the values
a plain Read returns, Factory Reset resets (with its three options), Clear Multi-turn clears, a
full turn at the factory profile takes the XL330-M288's physical time, and what is not emulated
is refused with the real status error.
"""

import time

import dynamixel_sdk.port_handler as sdk_port_handler
import pytest

from dynamixel_sdk import (
    COMM_SUCCESS,
    GroupBulkRead,
    GroupSyncRead,
    GroupSyncWrite,
    PacketHandler,
    PortHandler,
)

from test_dxl_sdk import Emulator

IDS = list(range(1, 9))
BAUD = 1_000_000
TORQUE, LED, GOAL, MOVING, PRESENT = 64, 65, 116, 122, 132
# XL330-M288 e-Manual: Indirect Address 1 at 168, Indirect Data 1 at 208.
IND_ADDR, IND_DATA = 168, 208


def signed32(v):
    return v - (1 << 32) if v & 0x80000000 else v


@pytest.fixture()
def bus(monkeypatch):
    # The SDK waits 2 × 16 ms + the wire time for a reply; a loaded CI host can take longer to
    # schedule the emulator. Waiting longer changes no answer, only how long a timeout takes.
    monkeypatch.setattr(sdk_port_handler, "LATENCY_TIMER", 150)
    emu = Emulator("--baud", str(BAUD), "--motion", "hold-work", "--seed", "5")
    port = PortHandler(emu.path)
    assert port.openPort() and port.setBaudRate(BAUD)
    ph = PacketHandler(2.0)
    yield port, ph
    port.closePort()
    emu.close()


def sample(port, ph, i):
    """(Realtime Tick in ms, Present Position) from one read of 120..135: the servo's clock."""
    d, res, err = ph.readTxRx(port, i, 120, 16)
    assert res == COMM_SUCCESS and err == 0, (res, err)
    return d[0] | d[1] << 8, signed32(int.from_bytes(bytes(d[12:16]), "little"))


def cruise_speed(port, ph, i, start, goal):
    """Moves servo `i` from `start` to `goal`; returns the speed (ticks/s, on the servo's clock)
    between 20 % and 80 % of the way, and the move's host time."""
    ok(ph.write4ByteTxRx(port, i, GOAL, goal))
    t0 = time.monotonic()
    pts = []
    while time.monotonic() - t0 < 5.0:
        tick, pos = sample(port, ph, i)
        pts.append((tick, pos))
        if abs(pos - goal) <= 20:
            break
    span = goal - start
    mid = [(t, p) for t, p in pts if 0.2 <= (p - start) / span <= 0.8]
    assert len(mid) >= 2, pts
    (ta, pa), (tb, pb) = mid[0], mid[-1]
    dt = ((tb - ta) % 32768) / 1000.0
    assert dt > 0.1, mid
    return abs(pb - pa) / dt, time.monotonic() - t0


def ok(res_err):
    res, err = res_err
    assert res == COMM_SUCCESS and err == 0, (res, err)


def read4(port, ph, i, addr):
    v, res, err = ph.read4ByteTxRx(port, i, addr)
    assert res == COMM_SUCCESS and err == 0, (res, err)
    return signed32(v)


def wait_until(pred, timeout):
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        if pred():
            return time.monotonic() - t0
        time.sleep(0.005)
    raise AssertionError("condition not reached in %.1f s" % timeout)


def test_indirect_data_mirrors_goal_led_and_present_position(bus):
    port, ph = bus
    for k, target in enumerate([GOAL, GOAL + 1, GOAL + 2, GOAL + 3, LED]):
        ok(ph.write2ByteTxRx(port, 1, IND_ADDR + 2 * k, target))
    for k, target in enumerate([PRESENT, PRESENT + 1, PRESENT + 2, PRESENT + 3, MOVING]):
        ok(ph.write2ByteTxRx(port, 1, IND_ADDR + 10 + 2 * k, target))
    ok(ph.write1ByteTxRx(port, 1, TORQUE, 1))
    gsw = GroupSyncWrite(port, ph, IND_DATA, 5)
    assert gsw.addParam(1, list((1500).to_bytes(4, "little")) + [1])
    assert gsw.txPacket() == COMM_SUCCESS
    # The indirect write reached Goal Position and LED.
    assert read4(port, ph, 1, GOAL) == 1500
    v, res, err = ph.read1ByteTxRx(port, 1, LED)
    assert (v, res, err) == (1, COMM_SUCCESS, 0)
    gsr = GroupSyncRead(port, ph, IND_DATA + 5, 5)
    assert gsr.addParam(1)

    def reached():
        assert gsr.txRxPacket() == COMM_SUCCESS
        return abs(signed32(gsr.getData(1, IND_DATA + 5, 4)) - 1500) <= 20

    wait_until(reached, 5.0)
    # Indirect Present Position equals the direct one once the servo stands still.
    wait_until(lambda: ph.read1ByteTxRx(port, 1, MOVING)[0] == 0, 2.0)
    assert gsr.txRxPacket() == COMM_SUCCESS
    assert signed32(gsr.getData(1, IND_DATA + 5, 4)) == read4(port, ph, 1, PRESENT)
    assert gsr.getData(1, IND_DATA + 9, 1) == 0
    # Through the indirection a read-only target stays read-only: Access Error.
    res, err = ph.write4ByteTxRx(port, 1, IND_DATA + 5, 0)
    assert res == COMM_SUCCESS and err & 0x7F == 7
    # The example's addresses 224.. are the XM430's: past the XL330's table, Access Error.
    _, res, err = ph.readTxRx(port, 1, 224, 5)
    assert res == COMM_SUCCESS and err & 0x7F == 7


def test_fast_sync_read_and_fast_bulk_read_return_what_read_returns(bus):
    port, ph = bus
    goals = [1000 + 300 * i for i in IDS]
    for i in IDS:
        ok(ph.write1ByteTxRx(port, i, TORQUE, 1))
    gsw = GroupSyncWrite(port, ph, GOAL, 4)
    for i, g in zip(IDS, goals):
        assert gsw.addParam(i, list(g.to_bytes(4, "little")))
    assert gsw.txPacket() == COMM_SUCCESS
    time.sleep(0.8)
    wait_until(
        lambda: all(ph.read1ByteTxRx(port, i, MOVING)[0] == 0 for i in IDS), 3.0
    )
    direct = {i: read4(port, ph, i, PRESENT) for i in IDS}
    for i, g in zip(IDS, goals):
        assert abs(direct[i] - g) <= 2, (i, direct[i], g)
    gsr = GroupSyncRead(port, ph, PRESENT, 4)
    for i in IDS:
        assert gsr.addParam(i)
    assert gsr.fastSyncRead() == COMM_SUCCESS
    assert {i: signed32(gsr.getData(i, PRESENT, 4)) for i in IDS} == direct

    ok(ph.write1ByteTxRx(port, 2, LED, 1))
    gbr = GroupBulkRead(port, ph)
    assert gbr.addParam(1, PRESENT, 4)
    assert gbr.addParam(2, LED, 1)
    assert gbr.addParam(3, 7, 1)  # ID
    assert gbr.fastBulkRead() == COMM_SUCCESS
    assert signed32(gbr.getData(1, PRESENT, 4)) == direct[1]
    assert gbr.getData(2, LED, 1) == 1
    assert gbr.getData(3, 7, 1) == 3


def test_factory_reset_options(bus):
    port, ph = bus
    # 0x02: everything but ID and baud rate.
    ok(ph.write1ByteTxRx(port, 4, LED, 1))
    ok(ph.write1ByteTxRx(port, 4, 9, 0))  # Return Delay Time
    ok(ph.factoryReset(port, 4, 0x02))
    assert ph.read1ByteTxRx(port, 4, LED)[0] == 0
    assert ph.read1ByteTxRx(port, 4, 9)[0] == 250
    # 0x01: the ID stays, the baud rate goes back to 57 600.
    ok(ph.factoryReset(port, 4, 0x01))
    assert ph.ping(port, 4)[1] != COMM_SUCCESS
    assert port.setBaudRate(57_600)
    v, res, err = ph.read1ByteTxRx(port, 4, 8)
    assert (v, res, err) == (1, COMM_SUCCESS, 0)
    # 0xFF: the ID goes back to 1 as well.
    ok(ph.factoryReset(port, 4, 0xFF))
    assert ph.ping(port, 4)[1] != COMM_SUCCESS
    # An option that does not exist: Data Range Error, nothing reset.
    assert port.setBaudRate(BAUD)
    res, err = ph.factoryReset(port, 5, 0x07)
    assert res == COMM_SUCCESS and err & 0x7F == 4
    assert ph.ping(port, 5)[1] == COMM_SUCCESS


def test_clear_multi_turn_clears(bus):
    port, ph = bus
    ok(ph.write1ByteTxRx(port, 1, 11, 4))  # extended position
    ok(ph.write1ByteTxRx(port, 1, TORQUE, 1))
    start = read4(port, ph, 1, PRESENT)
    goal = start + 2 * 4096 + 500
    ok(ph.write4ByteTxRx(port, 1, GOAL, goal))
    time.sleep(0.1)
    # While the servo moves, Clear is a Result Fail.
    res, err = ph.clearMultiTurn(port, 1)
    assert res == COMM_SUCCESS and err & 0x7F == 1
    wait_until(lambda: ph.read1ByteTxRx(port, 1, MOVING)[0] == 0, 4.0)
    before = read4(port, ph, 1, PRESENT)
    assert before > 4096 and abs(before - goal) <= 2
    ok(ph.clearMultiTurn(port, 1))
    after = read4(port, ph, 1, PRESENT)
    assert after == before % 4096
    time.sleep(0.1)
    assert read4(port, ph, 1, PRESENT) == after


def test_a_full_turn_takes_the_physical_time(bus):
    port, ph = bus
    ok(ph.write1ByteTxRx(port, 1, TORQUE, 1))
    ok(ph.write4ByteTxRx(port, 1, GOAL, 0))
    wait_until(lambda: abs(read4(port, ph, 1, PRESENT)) <= 2, 3.0)
    # Factory profile (0, 0): the Velocity Limit, 445 × 0.229 rpm = 101.9 rpm = 6957 ticks/s,
    # so a full turn takes ≈ 0.6 s.
    v, took = cruise_speed(port, ph, 1, 0, 4095)
    assert abs(v - 6957) < 0.04 * 6957, v
    assert 0.55 < took < 2.0, took
    # Profile Velocity 200 (45.8 rpm = 3127 ticks/s): 1.3 s back.
    ok(ph.write4ByteTxRx(port, 1, 112, 200))
    v, took = cruise_speed(port, ph, 1, 4095, 0)
    assert abs(v - 3127) < 0.04 * 3127, v
    assert 1.25 < took < 3.0, took


def test_what_is_not_emulated_is_refused(bus):
    port, ph = bus
    # Action without a Reg Write: Instruction Error; with one, the write lands at Action.
    # (The SDK sends Action without reading its status packet: read that from the port.)
    def action():
        assert ph.action(port, 3) == COMM_SUCCESS
        time.sleep(0.2)
        reply = list(port.readPort(64))
        assert reply[:5] == [0xFF, 0xFF, 0xFD, 0x00, 3] and reply[7] == 0x55, reply
        return reply[8]

    assert action() & 0x7F == 2
    ok(ph.regWriteTxRx(port, 3, LED, 1, [1]))
    assert ph.read1ByteTxRx(port, 3, LED)[0] == 0
    assert ph.read1ByteTxRx(port, 3, 69)[0] == 1  # Registered Instruction
    assert action() == 0
    assert ph.read1ByteTxRx(port, 3, LED)[0] == 1
    # Control Table Backup (0x20) is not emulated: Instruction Error, never success.
    txpacket = [0] * 15
    txpacket[4] = 3
    txpacket[5], txpacket[6] = 8, 0
    txpacket[7] = 0x20
    txpacket[8:13] = [0x01, 0x43, 0x54, 0x52, 0x4C]
    _, res, err = ph.txRxPacket(port, txpacket)
    assert res == COMM_SUCCESS and err & 0x7F == 2


def test_profile_and_velocity_limit_writes_are_range_checked(bus):
    port, ph = bus
    PROFILE_ACC, PROFILE_VEL, VEL_LIMIT, DRIVE_MODE = 108, 112, 44, 10

    def write4(addr, v):
        res, err = ph.write4ByteTxRx(port, 2, addr, v)
        assert res == COMM_SUCCESS, res
        return err & 0x7F

    # XL330-M288 e-Manual ranges: Profile Velocity and Acceleration 0–32 767, Velocity Limit
    # 0–2 047. Beyond them: Data Range Error (0x04) and the register keeps its value.
    assert write4(PROFILE_VEL, 32767) == 0
    assert write4(PROFILE_VEL, 32768) == 4
    assert write4(PROFILE_VEL, 0xFFFFFFFF) == 4
    assert read4(port, ph, 2, PROFILE_VEL) == 32767
    assert write4(PROFILE_ACC, 32767) == 0
    assert write4(PROFILE_ACC, 40000) == 4
    assert read4(port, ph, 2, PROFILE_ACC) == 32767
    ok(ph.write1ByteTxRx(port, 2, TORQUE, 0))
    assert write4(VEL_LIMIT, 2047) == 0
    assert write4(VEL_LIMIT, 2048) == 4
    assert read4(port, ph, 2, VEL_LIMIT) == 2047
    # The time-based profile (Drive Mode bit 2): Profile Acceleration up to 32 737 ms.
    ok(ph.write1ByteTxRx(port, 2, DRIVE_MODE, 4))
    assert write4(PROFILE_ACC, 32737) == 0
    assert write4(PROFILE_ACC, 32738) == 4
    assert read4(port, ph, 2, PROFILE_ACC) == 32737
