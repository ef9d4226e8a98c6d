"""The jaw servo drivers (roboscope_gym.hardware.jaw) on their stand-ins: calibration, the
configuration written on connect, the current bound of the squeeze, every fault, the Arduino line
protocol, the rig-file spec; and, where the real libraries are installed, the stand-ins' names and
signatures against theirs (those tests skip otherwise)."""

import errno
import inspect
import math
import pickle
import subprocess
import sys

import pytest

from roboscope_gym.config import DEFAULT
from roboscope_gym.hardware.errors import HardwareError
from roboscope_gym.hardware.jaw import (
    ADDR_CURRENT_LIMIT,
    ADDR_GOAL_CURRENT,
    ADDR_GOAL_POSITION,
    ADDR_OPERATING_MODE,
    ADDR_TORQUE_ENABLE,
    ArduinoJaw,
    DynamixelJaw,
    JawCalibration,
    JawDriver,
    JawError,
    NoJaw,
    make_jaw,
    validate_jaw_spec,
)
from roboscope_gym.hardware.standins import jaw as standin
from roboscope_gym.rcm.target import JAW_SQUEEZE

pytestmark = pytest.mark.hardware

OPEN = DEFAULT.tool.jaw_open
CLOSED_T, OPEN_T = 2100, 2900  # 800 ticks closed -> open; the squeeze goes 200 ticks past closed


class Clock:
    def __init__(self):
        self.t = 100.0

    def __call__(self):
        return self.t

    def advance(self, dt):
        self.t += dt


def dynamixel(limit=200, read_period_s=0.0, position=CLOSED_T, closed=CLOSED_T, opened=OPEN_T, model="XL330-M288",
              servo_baud=57600, baudrate=57600, connect=True):
    clock = Clock()
    sdk = standin.StandinDynamixelSDK(clock=clock)
    servo = sdk.add_jaw_servo("/dev/ttyUSB0", 1, closed_ticks=closed, open_ticks=opened, baudrate=servo_baud,
                              model=model)
    servo.turn_by_hand(position)
    jaw = DynamixelJaw("/dev/ttyUSB0", closed_ticks=closed, open_ticks=opened, current_limit=limit, servo_id=1,
                       baudrate=baudrate, arm="left", read_period_s=read_period_s, sdk=sdk, clock=clock)
    if connect:
        jaw.connect()
    return jaw, servo, sdk, clock


def arduino(timeout_s=0.01, **board):
    """A driver on a stand-in board; the serial timeouts it waits go by on a fake clock."""
    sleeps, clock = [], Clock()

    def sleep(s):
        sleeps.append(s)
        clock.advance(s)

    ser = standin.StandinSerialModule(sleep=sleep)
    b = ser.add_jaw_board("/dev/ttyACM0", closed_us=1000, open_us=2000, squeeze_us=250, **board)
    jaw = ArduinoJaw("/dev/ttyACM0", closed_us=1000, open_us=2000, arm="right", timeout_s=timeout_s, boot_s=2.0,
                     serial_module=ser, clock=clock)
    return jaw, b, ser, sleeps


# ---------------------------------------------------------------------------------------------
# errors and calibration
# ---------------------------------------------------------------------------------------------

def test_jaw_error_is_a_hardware_error_with_reason_arm_message_and_survives_pickling():
    e = JawError("jaw_no_answer", "the servo did not answer", "left")
    assert isinstance(e, HardwareError) and isinstance(e, RuntimeError)
    assert (e.reason, e.arm, e.message) == ("jaw_no_answer", "left", "the servo did not answer")
    assert str(e) == "left arm: the servo did not answer [jaw_no_answer]"
    back = pickle.loads(pickle.dumps(e))
    assert type(back) is JawError and (back.reason, back.arm, back.message) == (e.reason, e.arm, e.message)
    assert str(HardwareError("ur_lost", "no RTDE")) == "no RTDE [ur_lost]"


@pytest.mark.parametrize("closed,opened", [(CLOSED_T, OPEN_T), (OPEN_T, CLOSED_T)])
def test_calibration_closed_open_squeeze_and_clamping(closed, opened):
    cal = JawCalibration(closed, opened)
    span = opened - closed
    assert cal.to_device(0.0) == closed
    assert cal.to_device(OPEN) == pytest.approx(opened)
    assert cal.to_device(OPEN / 2) == pytest.approx(closed + span / 2)
    squeezed = closed + span * JAW_SQUEEZE / OPEN  # past closed, away from open
    assert cal.to_device(JAW_SQUEEZE) == pytest.approx(squeezed)
    assert (squeezed - closed) * span < 0 and abs(squeezed - closed) == pytest.approx(0.25 * abs(span))
    assert cal.press == pytest.approx(abs(squeezed - closed))
    assert cal.to_device(5.0) == pytest.approx(opened)  # clamped to open
    assert cal.to_device(-5.0) == pytest.approx(squeezed)  # clamped to the squeeze
    assert cal.to_angle(cal.to_device(0.3)) == pytest.approx(0.3)
    assert cal.to_angle(squeezed) == pytest.approx(JAW_SQUEEZE)
    assert cal.closing == (1 if closed > opened else -1)


def test_calibration_needs_two_positions():
    with pytest.raises(ValueError, match="closed and open"):
        JawCalibration(2100, 2100)


# ---------------------------------------------------------------------------------------------
# Dynamixel: configuration, mapping, motion, current bound
# ---------------------------------------------------------------------------------------------

def test_connect_sets_current_based_position_mode_current_limit_and_holds_where_the_jaws_are():
    jaw, servo, _, _ = dynamixel(limit=321, position=2500)
    assert servo.table[ADDR_OPERATING_MODE] == 5  # current-based position control
    assert servo.value(ADDR_CURRENT_LIMIT) == 321
    assert servo.value(ADDR_GOAL_CURRENT) == 321
    assert servo.torque_on
    assert servo.value(ADDR_GOAL_POSITION) == 2500 == jaw.goal_ticks  # no jump at torque on
    assert jaw.read() == pytest.approx((2500 - CLOSED_T) / (OPEN_T - CLOSED_T) * OPEN)
    # the EEPROM items were written with the torque off, and the torque came on last
    addresses = [a for a, _ in servo.writes]
    assert addresses.index(ADDR_OPERATING_MODE) < addresses.index(ADDR_CURRENT_LIMIT) < len(addresses) - 1
    assert servo.writes[0] == (ADDR_TORQUE_ENABLE, 0) and servo.writes[-1] == (ADDR_TORQUE_ENABLE, 1)
    assert isinstance(jaw, JawDriver) and jaw.measured


def test_reconnecting_to_a_configured_holding_servo_keeps_its_torque_and_goal():
    jaw, servo, sdk, clock = dynamixel()
    jaw.command(JAW_SQUEEZE)  # a grasp
    clock.advance(1.0)
    jaw.close()
    assert servo.torque_on  # close leaves the torque on
    n = len(servo.writes)
    again = DynamixelJaw("/dev/ttyUSB0", closed_ticks=CLOSED_T, open_ticks=OPEN_T, current_limit=200, sdk=sdk,
                         clock=clock)
    again.connect()
    assert (ADDR_TORQUE_ENABLE, 0) not in servo.writes[n:]  # the grasp was never let go
    assert not any(a in (ADDR_OPERATING_MODE, ADDR_CURRENT_LIMIT) for a, _ in servo.writes[n:])  # no EEPROM wear
    assert again.goal_ticks == servo.value(ADDR_GOAL_POSITION) == CLOSED_T - 200


@pytest.mark.parametrize("closed,opened", [(CLOSED_T, OPEN_T), (OPEN_T, CLOSED_T)])
def test_command_writes_the_calibrated_goal_position(closed, opened):
    jaw, servo, _, _ = dynamixel(closed=closed, opened=opened, position=closed)
    past = closed - (opened - closed) // 4  # the squeeze: a quarter of the span past closed
    for angle, ticks in [(OPEN, opened), (0.0, closed), (OPEN / 2, (closed + opened) // 2), (JAW_SQUEEZE, past),
                         (9.0, opened), (-9.0, past)]:
        jaw.command(angle)
        assert servo.value(ADDR_GOAL_POSITION) == ticks, angle


def test_negative_ticks_go_out_and_come_back_signed():
    # a calibration near tick 0 (the driver itself allows it; the rig spec refuses it, see below)
    jaw, servo, _, clock = dynamixel(closed=100, opened=900, position=100)
    servo.obstacle = None
    jaw.command(JAW_SQUEEZE)
    assert servo.value(ADDR_GOAL_POSITION) == -100
    clock.advance(1.0)
    assert jaw.read() == pytest.approx(JAW_SQUEEZE)


def test_connect_takes_over_a_servo_left_in_position_mode_with_its_torque_on():
    jaw, servo, sdk, _ = dynamixel(connect=False)
    port, ph = sdk.PortHandler("/dev/ttyUSB0"), sdk.PacketHandler(2.0)
    assert port.openPort() and port.setBaudRate(57600)
    assert ph.write1ByteTxRx(port, 1, ADDR_TORQUE_ENABLE, 1) == (standin.COMM_SUCCESS, 0)
    port.closePort()
    jaw.connect()  # torque off, mode 5, current limit, torque on
    assert servo.table[ADDR_OPERATING_MODE] == 5 and servo.value(ADDR_CURRENT_LIMIT) == 200 and servo.torque_on


def test_the_standin_servo_keeps_the_control_tables_rules():
    sdk = standin.StandinDynamixelSDK()
    servo = sdk.add_servo("/dev/ttyUSB0", 3, model="XM430-W350", position=1000)
    port, ph = sdk.PortHandler("/dev/ttyUSB0"), sdk.PacketHandler(2.0)
    assert port.setBaudRate(1234) is False
    assert port.openPort() and port.setBaudRate(57600) and port.getBaudRate() == 57600
    assert ph.ping(port, 3) == (1020, standin.COMM_SUCCESS, 0)
    assert ph.read4ByteTxRx(port, 3, 132) == (1000, standin.COMM_SUCCESS, 0)
    assert ph.write1ByteTxRx(port, 3, 64, 1) == (standin.COMM_SUCCESS, 0)
    # EEPROM with the torque on, a read-only item, a value out of range, a wrong length
    assert ph.write1ByteTxRx(port, 3, 11, 5) == (standin.COMM_SUCCESS, standin.ERRNUM_ACCESS)
    assert ph.write4ByteTxRx(port, 3, 132, 5) == (standin.COMM_SUCCESS, standin.ERRNUM_ACCESS)
    assert ph.write2ByteTxRx(port, 3, 102, 1194) == (standin.COMM_SUCCESS, standin.ERRNUM_DATA_RANGE)
    assert ph.write2ByteTxRx(port, 3, 116, 5) == (standin.COMM_SUCCESS, standin.ERRNUM_DATA_LENGTH)
    assert servo.table[11] == 3 and servo.writes == [(64, 1)]
    servo.not_answering = True
    assert ph.read4ByteTxRx(port, 3, 132) == (0, standin.COMM_RX_TIMEOUT, 0)
    servo.not_answering = False
    servo.inject_hardware_error(standin.HW_OVERLOAD)
    assert ph.read1ByteTxRx(port, 3, 70) == (standin.HW_OVERLOAD, standin.COMM_SUCCESS, standin.ERRBIT_ALERT)
    assert ph.write1ByteTxRx(port, 3, 64, 1) == (standin.COMM_SUCCESS,
                                                 standin.ERRBIT_ALERT | standin.ERRNUM_RESULT_FAIL)
    assert ph.reboot(port, 3) == (standin.COMM_SUCCESS, 0)
    assert servo.hardware_error == 0 and not servo.torque_on
    servo.turn_by_hand(-100)  # past tick 0 with the torque off: after a reboot it reads within the turn
    assert ph.reboot(port, 3) == (standin.COMM_SUCCESS, 0)
    assert ph.read4ByteTxRx(port, 3, 132)[0] == 3996
    port.closePort()
    with pytest.raises(standin.SerialException, match="could not open port /dev/ttyUSB1"):
        sdk.PortHandler("/dev/ttyUSB1").openPort()


def test_the_servo_moves_at_a_finite_speed_and_read_measures_it():
    jaw, servo, _, clock = dynamixel()
    jaw.command(OPEN)
    clock.advance(0.25)  # 1600 ticks/s: 400 of the 800 ticks
    assert jaw.read() == pytest.approx(OPEN / 2)
    clock.advance(1.0)
    assert jaw.read() == pytest.approx(OPEN)


def test_the_current_limit_bounds_how_hard_the_squeeze_presses():
    depths = {}
    for limit in (100, 400):
        jaw, servo, _, clock = dynamixel(limit=limit)
        jaw.command(JAW_SQUEEZE)  # goal 200 ticks past closed
        clock.advance(1.0)
        present = servo.value(132)
        depths[limit] = CLOSED_T - present
        assert servo.value(126) == -limit  # pressing at the current bound, toward closed
        assert present > CLOSED_T - 200  # the goal is not reached: the jaws cannot crush
        assert jaw.read() < 0.0  # a squeezed jaw reads past closed
    assert depths == {100: 25, 400: 100}  # stiffness 4 units a tick: depth = limit / 4


def test_an_unchanged_target_sends_no_packet_and_reads_come_at_the_read_period():
    jaw, servo, sdk, clock = dynamixel(read_period_s=0.02)
    dev = sdk.devices["/dev/ttyUSB0"]
    jaw.command(0.3)
    n = dev.packets
    jaw.command(0.3)
    jaw.command(0.3 + 1e-6)  # the same tick
    assert dev.packets == n
    a = jaw.read()
    assert dev.packets == n + 1
    clock.advance(0.01)
    assert jaw.read() == a and dev.packets == n + 1  # inside the period: the last value read
    clock.advance(0.01)
    assert jaw.read() > a and dev.packets == n + 2  # moved on; read again


def test_hold_stops_an_opening_but_keeps_a_grasp_pressing():
    jaw, servo, _, clock = dynamixel()
    jaw.command(OPEN)
    clock.advance(0.1)
    jaw.hold()
    stop = servo.value(132)
    assert CLOSED_T < stop < OPEN_T and jaw.goal_ticks == servo.value(ADDR_GOAL_POSITION) == stop
    clock.advance(1.0)
    assert servo.value(132) == stop  # stopped where it was
    # a grasp: goal past the contact; hold keeps the press (bounded by the current limit)
    jaw.command(JAW_SQUEEZE)
    clock.advance(1.0)
    jaw.hold()
    assert servo.value(ADDR_GOAL_POSITION) == CLOSED_T - 200 and servo.value(126) == -200
    # closing freely from open: stops within one squeeze (200 ticks) of where the jaws were
    jaw.command(OPEN)
    clock.advance(1.0)
    jaw.command(0.0)
    clock.advance(0.1)  # 160 ticks on the way
    at = servo.value(132)
    jaw.hold()
    assert servo.value(ADDR_GOAL_POSITION) == at - 200


def test_command_refuses_a_non_finite_target_and_a_driver_not_connected():
    jaw, *_ = dynamixel(connect=False)
    with pytest.raises(JawError) as e:
        jaw.command(0.2)
    assert e.value.reason == "jaw_not_connected"
    jaw.connect()
    with pytest.raises(ValueError, match="finite"):
        jaw.command(math.nan)


# ---------------------------------------------------------------------------------------------
# Dynamixel faults
# ---------------------------------------------------------------------------------------------

def test_a_servo_that_stops_answering_raises_no_answer_in_one_call():
    jaw, servo, sdk, _ = dynamixel()
    servo.not_answering = True
    with pytest.raises(JawError) as e:
        jaw.command(0.4)
    assert e.value.reason == "jaw_no_answer" and e.value.arm == "left"
    assert "id 1" in str(e.value) and "/dev/ttyUSB0" in str(e.value)
    with pytest.raises(JawError) as e:
        jaw.read()
    assert e.value.reason == "jaw_no_answer"
    assert sdk.devices["/dev/ttyUSB0"].waited_s > 0.03  # the real SDK's packet timeout, twice


@pytest.mark.parametrize("bits,word", [(standin.HW_OVERLOAD, "overload"), (standin.HW_OVERHEATING, "overheating"),
                                       (standin.HW_INPUT_VOLTAGE, "input voltage")])
def test_a_hardware_error_bit_raises_hardware_error_naming_it(bits, word):
    jaw, servo, _, _ = dynamixel()
    servo.inject_hardware_error(bits)
    with pytest.raises(JawError) as e:
        jaw.command(0.4)
    assert e.value.reason == "jaw_hardware_error" and word in e.value.message
    with pytest.raises(JawError) as e:
        jaw.read()
    assert e.value.reason == "jaw_hardware_error"


def test_after_an_overload_a_reboot_and_connect_bring_the_jaw_back():
    jaw, servo, _, clock = dynamixel()
    servo.inject_hardware_error(standin.HW_OVERLOAD)
    assert not servo.torque_on  # the servo's shutdown
    with pytest.raises(JawError) as e:
        jaw.command(0.1)
    assert e.value.reason == "jaw_hardware_error"
    jaw.reboot()
    assert servo.reboots == 1 and servo.hardware_error == 0
    jaw.connect()
    jaw.command(OPEN)
    clock.advance(1.0)
    assert jaw.read() == pytest.approx(OPEN)


def test_a_hardware_error_present_at_connect_raises_hardware_error():
    jaw, servo, _, _ = dynamixel(connect=False)
    servo.inject_hardware_error(standin.HW_OVERHEATING)
    with pytest.raises(JawError) as e:
        jaw.connect()
    assert e.value.reason == "jaw_hardware_error" and "overheating" in e.value.message


@pytest.mark.parametrize("code,words", [(None, "No such file"), (errno.EACCES, "Permission denied"),
                                        (errno.EBUSY, "busy")])
def test_a_port_that_cannot_be_opened_raises_connect_naming_the_device(code, words):
    sdk = standin.StandinDynamixelSDK()
    if code is not None:
        sdk.add_device("/dev/ttyUSB7", open_error=code)
    jaw = DynamixelJaw("/dev/ttyUSB7", closed_ticks=CLOSED_T, open_ticks=OPEN_T, current_limit=200, arm="right",
                       sdk=sdk)
    with pytest.raises(JawError) as e:
        jaw.connect()
    assert e.value.reason == "jaw_connect" and e.value.arm == "right"
    assert "/dev/ttyUSB7" in e.value.message and words in e.value.message and "dialout" in e.value.message


@pytest.mark.parametrize("servo_baud,servo_id", [(1000000, 1), (57600, 2)])
def test_no_servo_at_the_id_or_baud_rate_raises_connect_naming_both(servo_baud, servo_id):
    sdk = standin.StandinDynamixelSDK()
    sdk.add_jaw_servo("/dev/ttyUSB0", servo_id, closed_ticks=CLOSED_T, open_ticks=OPEN_T, baudrate=servo_baud)
    jaw = DynamixelJaw("/dev/ttyUSB0", closed_ticks=CLOSED_T, open_ticks=OPEN_T, current_limit=200, sdk=sdk)
    with pytest.raises(JawError) as e:
        jaw.connect()
    assert e.value.reason == "jaw_connect"
    assert "id 1" in e.value.message and "57600 baud" in e.value.message and "power" in e.value.message
    assert jaw._port is None  # the port was closed again


def test_a_current_limit_above_the_models_maximum_is_rejected_by_the_servo():
    jaw, servo, _, _ = dynamixel(limit=1500, model="XM430-W350", connect=False)  # XM430: at most 1193
    with pytest.raises(JawError) as e:
        jaw.connect()
    assert e.value.reason == "jaw_rejected" and "current limit 1500" in e.value.message
    assert "out of range" in e.value.message


def test_a_pulled_cable_raises_comm():
    jaw, _, sdk, _ = dynamixel()
    sdk.devices["/dev/ttyUSB0"].unplugged = True
    with pytest.raises(JawError) as e:
        jaw.command(0.5)
    assert e.value.reason == "jaw_comm" and "cable" in e.value.message


def test_calibration_by_hand_with_the_torque_off():
    jaw, servo, _, _ = dynamixel()
    jaw.torque_off()
    servo.turn_by_hand(2123)
    assert jaw.present_ticks() == 2123
    jaw.torque_off()
    servo.turn_by_hand(2950)
    assert jaw.present_ticks() == 2950


# ---------------------------------------------------------------------------------------------
# Arduino
# ---------------------------------------------------------------------------------------------

def test_arduino_line_protocol_round_trip():
    jaw, board, _, sleeps = arduino()
    jaw.connect()
    assert board.received == ["Q"] and board.resets == 1
    assert sleeps == []  # READY was there: no wait for the rest of boot_s
    assert math.isnan(jaw.read()) and not jaw.measured  # no pulse yet: nothing known
    for angle, us in [(0.0, 1000), (OPEN, 2000), (OPEN / 2, 1500), (JAW_SQUEEZE, 750), (9.0, 2000), (-9.0, 750)]:
        jaw.command(angle)
        assert board.received[-1] == f"J {us}" and board.pulse == us == jaw.pulse_us
        assert jaw.read() == pytest.approx(JawCalibration(1000, 2000).to_angle(us))
    n = len(board.received)
    jaw.command(-9.0)  # the same pulse: nothing sent
    assert len(board.received) == n
    jaw.close()
    assert board.pulse == 750  # the sketch keeps the last pulse: the grasp holds
    assert isinstance(jaw, JawDriver)


def test_arduino_squeeze_us_bounds_the_squeeze():
    ser = standin.StandinSerialModule(sleep=lambda s: None)
    board = ser.add_jaw_board("/dev/ttyACM0", closed_us=2000, open_us=1000, squeeze_us=100)
    jaw = make_jaw({"driver": "arduino", "device": "/dev/ttyACM0", "closed_us": 2000, "open_us": 1000,
                    "squeeze_us": 100, "boot_s": 0.0}, "left", serial_module=ser)
    jaw.connect()
    jaw.command(JAW_SQUEEZE)
    assert board.pulse == 2100


def test_arduino_that_stops_answering_raises_no_answer_in_one_call():
    jaw, board, _, sleeps = arduino(timeout_s=0.02)
    jaw.connect()
    board.not_answering = True
    with pytest.raises(JawError) as e:
        jaw.command(0.3)
    assert e.value.reason == "jaw_no_answer" and "/dev/ttyACM0" in e.value.message and e.value.arm == "right"
    assert "did not answer the pulse J" in e.value.message
    assert sleeps[-1] == 0.02  # it waited the serial timeout once


def test_arduino_not_answering_at_connect_raises_connect():
    jaw, board, _, sleeps = arduino()
    board.not_answering = True
    with pytest.raises(JawError) as e:
        jaw.connect()
    assert e.value.reason == "jaw_connect" and "sketch" in e.value.message
    assert sum(sleeps) == pytest.approx(2.0 + 0.01)  # waited boot_s for READY, then the query's timeout


def test_arduino_garbage_range_and_pulled_cable():
    jaw, board, _, _ = arduino()
    jaw.connect()
    board.garbled = True
    with pytest.raises(JawError) as e:
        jaw.command(0.3)
    assert e.value.reason == "jaw_comm"
    board.garbled = False
    board.max_us = 1800  # a sketch whose MAX_US is below open_us
    with pytest.raises(JawError) as e:
        jaw.command(OPEN)
    assert e.value.reason == "jaw_rejected" and "MAX_US" in e.value.message
    board.unplugged = True
    with pytest.raises(JawError) as e:
        jaw.command(0.1)
    assert e.value.reason == "jaw_comm"


def test_arduino_port_that_cannot_be_opened_raises_connect_naming_the_device():
    ser = standin.StandinSerialModule(sleep=lambda s: None)
    jaw = ArduinoJaw("/dev/ttyACM3", closed_us=1000, open_us=2000, serial_module=ser)
    with pytest.raises(JawError) as e:
        jaw.connect()
    assert e.value.reason == "jaw_connect" and "/dev/ttyACM3" in e.value.message
    assert "No such file or directory" in e.value.message


# ---------------------------------------------------------------------------------------------
# the rig file's jaw section
# ---------------------------------------------------------------------------------------------

DXL = {"driver": "dynamixel", "device": "/dev/ttyUSB0", "baudrate": 57600, "id": 1, "closed_ticks": 2100,
       "open_ticks": 2900, "current_limit": 200}
ARD = {"driver": "arduino", "device": "/dev/ttyACM0", "baudrate": 115200, "closed_us": 1000, "open_us": 2000}


def test_validate_fills_the_defaults():
    assert validate_jaw_spec({k: v for k, v in DXL.items() if k not in ("baudrate", "id")}, "left") == {
        **DXL, "read_period_s": 0.02, "protocol": 2.0}
    a = validate_jaw_spec(ARD, "right")
    assert a["squeeze_us"] == 250 and a["timeout_s"] == 0.05 and a["boot_s"] == 2.0
    assert validate_jaw_spec({"driver": "none"}, "left") == {"driver": "none"}
    s = validate_jaw_spec({"driver": "standin_dynamixel"}, "left")
    assert (s["closed_ticks"], s["open_ticks"], s["current_limit"]) == (2100, 2900, 200)


@pytest.mark.parametrize("change,words", [
    ({"driver": "dynamixl"}, ["'driver'", "dynamixl", "standin_dynamixel"]),
    ({"device": None}, ["'device'"]),
    ({"device": ""}, ["'device'"]),
    ({"open_ticks": 2100}, ["'open_ticks'", "2100", "closed_ticks"]),
    ({"closed_ticks": 5000}, ["'closed_ticks'", "5000", "0..4095"]),
    ({"open_ticks": -1}, ["'open_ticks'", "-1", "0..4095"]),
    ({"closed_ticks": 2100.5}, ["'closed_ticks'", "2100.5", "integer"]),
    ({"closed_ticks": 50, "open_ticks": 850}, ["'closed_ticks'", "-150", "one turn"]),
    ({"baudrate": 1234}, ["'baudrate'", "1234", "57600"]),
    ({"baudrate": 4500000}, ["'baudrate'", "4500000"]),
    ({"id": 300}, ["'id'", "300", "0..252"]),
    ({"id": True}, ["'id'", "True"]),
    ({"current_limit": 0}, ["'current_limit'", "0", "mA"]),
    ({"current_limit": 5000}, ["'current_limit'", "5000"]),
    ({"protocol": 1.0}, ["'protocol'", "2.0"]),
    ({"read_period_s": -1}, ["'read_period_s'", "-1"]),
    ({"current_limt": 100}, ["'current_limt'", "current_limit"]),
    ({"closed_us": 1000}, ["'closed_us'", "dynamixel"]),
])
def test_a_bad_dynamixel_spec_names_the_key_the_value_and_what_is_allowed(change, words):
    with pytest.raises(ValueError) as e:
        validate_jaw_spec({**DXL, **change}, "left")
    msg = str(e.value)
    assert msg.startswith("left jaw"), msg
    assert all(w in msg for w in words), msg


@pytest.mark.parametrize("change,words", [
    ({"closed_us": 100}, ["'closed_us'", "100", "500..2500"]),
    ({"open_us": 1000}, ["'open_us'", "closed_us"]),
    ({"baudrate": 12345}, ["'baudrate'", "12345", "115200"]),
    ({"timeout_s": 0}, ["'timeout_s'", "0"]),
    ({"boot_s": 60}, ["'boot_s'", "60"]),
    ({"squeeze_us": 1000}, ["'squeeze_us'", "1000", "0..250"]),
    ({"closed_us": 600, "open_us": 1600, "squeeze_us": 200}, ["'squeeze_us'", "400 us"]),
    ({"current_limit": 200}, ["'current_limit'", "arduino"]),
])
def test_a_bad_arduino_spec_names_the_key_the_value_and_what_is_allowed(change, words):
    with pytest.raises(ValueError) as e:
        validate_jaw_spec({**ARD, **change}, "right")
    msg = str(e.value)
    assert msg.startswith("right jaw") and all(w in msg for w in words), msg


@pytest.mark.parametrize("spec,arm,words", [
    ({"device": "/dev/ttyUSB0"}, "left", ["'driver'", "missing"]),
    ({"driver": "dynamixel", "device": "/dev/ttyUSB0"}, "left",
     ["'closed_ticks'", "'open_ticks'", "'current_limit'"]),
    (["dynamixel"], "left", ["table"]),
    ({"driver": "none"}, "middle", ["'middle'", "left"]),
    ({"driver": "none", "device": "/dev/ttyUSB0"}, "left", ["'device'"]),
])
def test_a_malformed_spec_is_refused(spec, arm, words):
    with pytest.raises(ValueError) as e:
        validate_jaw_spec(spec, arm)
    assert all(w in str(e.value) for w in words), str(e.value)


def test_make_jaw_builds_each_driver():
    assert isinstance(make_jaw({"driver": "none"}, "left"), NoJaw)
    sdk = standin.StandinDynamixelSDK()
    sdk.add_jaw_servo("/dev/ttyUSB0", 1, closed_ticks=2100, open_ticks=2900)
    jaw = make_jaw(DXL, "left", sdk=sdk)
    assert isinstance(jaw, DynamixelJaw) and jaw.sdk is sdk and jaw.arm == "left"
    jaw.connect()
    assert sdk.servo("/dev/ttyUSB0").torque_on
    for driver, cls in [("standin_dynamixel", DynamixelJaw), ("standin_arduino", ArduinoJaw)]:
        j = make_jaw({"driver": driver, "read_period_s": 0.0} if "dyn" in driver else {"driver": driver}, "right")
        assert isinstance(j, cls) and j.arm == "right"
        j.connect()
        j.command(OPEN)
        j.close()


def test_the_standin_dynamixel_of_make_jaw_presses_on_closed_jaws_with_a_bound():
    clock = Clock()
    sdk = standin.StandinDynamixelSDK(clock=clock)
    jaw = make_jaw({"driver": "standin_dynamixel", "read_period_s": 0.0, "current_limit": 120}, "left", sdk=sdk)
    jaw.connect()  # make_jaw put a servo on the stand-in, its jaws meeting at closed_ticks
    assert jaw.read() == 0.0
    jaw.command(JAW_SQUEEZE)
    clock.advance(1.0)
    assert jaw.read() == pytest.approx(-30 * OPEN / 800)  # 120 / 4 = 30 ticks past closed, not 200


def test_no_jaw_keeps_the_commanded_angle():
    jaw = make_jaw({"driver": "none"}, "left")
    jaw.connect()
    assert math.isnan(jaw.read()) and not jaw.measured
    jaw.command(0.2)
    assert jaw.read() == 0.2
    jaw.command(-3.0)
    assert jaw.read() == JAW_SQUEEZE
    jaw.hold()
    jaw.close()
    assert isinstance(jaw, JawDriver)


def test_the_real_drivers_name_the_extra_to_install(monkeypatch):
    monkeypatch.setitem(sys.modules, "dynamixel_sdk", None)  # import fails as if not installed
    monkeypatch.setitem(sys.modules, "serial", None)
    with pytest.raises(ImportError, match=r"pip install 'roboscope-gym\[ur\]'"):
        make_jaw(DXL, "left")
    with pytest.raises(ImportError, match=r"pip install 'roboscope-gym\[ur\]'"):
        make_jaw(ARD, "left")


def test_importing_the_drivers_loads_no_hardware_library_and_no_mujoco():
    code = ("import sys, roboscope_gym.hardware.jaw, roboscope_gym.hardware.standins.jaw; "
            "print(sorted(m for m in ('dynamixel_sdk', 'serial', 'mujoco', 'rtde_control') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.strip() == "[]"


# ---------------------------------------------------------------------------------------------
# the stand-ins against the real libraries (skipped where they are not installed)
# ---------------------------------------------------------------------------------------------

def _public_methods(cls):
    return {n: f for n, f in vars(cls).items() if callable(f) and not n.startswith("_")}


def test_the_dynamixel_standin_has_the_real_sdks_names_signatures_and_texts():
    real = pytest.importorskip("dynamixel_sdk")
    from dynamixel_sdk.protocol2_packet_handler import Protocol2PacketHandler

    fake = standin.StandinDynamixelSDK()
    for name in standin.SDK_NAMES:
        assert hasattr(real, name), name
        if not callable(getattr(real, name)):
            assert getattr(fake, name) == getattr(real, name), name
    assert inspect.signature(fake.PortHandler) == inspect.signature(real.PortHandler)
    assert inspect.signature(fake.PacketHandler) == inspect.signature(real.PacketHandler)
    assert list(real.PortHandler("x").__dict__) == [k for k in fake.PortHandler("x").__dict__ if not k.startswith("_")]
    for cls, real_cls in [(standin.StandinPortHandler, real.PortHandler),
                          (standin.StandinPacketHandler, Protocol2PacketHandler)]:
        methods = _public_methods(cls)
        assert len(methods) >= 7
        for name, f in methods.items():
            assert hasattr(real_cls, name), f"{real_cls.__name__} has no {name}"
            assert inspect.signature(f) == inspect.signature(getattr(real_cls, name)), name
    ph, rp = fake.PacketHandler(2.0), real.PacketHandler(2.0)
    assert isinstance(rp, Protocol2PacketHandler)
    for r in (0, -1000, -1001, -1002, -2000, -3000, -3001, -3002, -9000, 5):
        assert ph.getTxRxResult(r) == rp.getTxRxResult(r), r
    for e in range(0, 9):
        for alert in (0, 128):
            assert ph.getRxPacketError(e | alert) == rp.getRxPacketError(e | alert), e | alert
    probe = set(standin.SDK_BAUDRATES) | {1200, 2400, 4800, 14400, 250000, 4500000, 6000000, 10500000}
    assert {b for b in probe if real.PortHandler("x").getCFlagBaud(b) > 0} == set(standin.SDK_BAUDRATES)


def test_the_real_sdk_refuses_an_absent_device_as_the_standin_does():
    real = pytest.importorskip("dynamixel_sdk")
    jaw = DynamixelJaw("/dev/roboscope-no-such-jaw", closed_ticks=CLOSED_T, open_ticks=OPEN_T, current_limit=200,
                       arm="left", sdk=real)
    with pytest.raises(JawError) as e:
        jaw.connect()
    fake = DynamixelJaw("/dev/roboscope-no-such-jaw", closed_ticks=CLOSED_T, open_ticks=OPEN_T, current_limit=200,
                        arm="left", sdk=standin.StandinDynamixelSDK())
    with pytest.raises(JawError) as f:
        fake.connect()
    assert e.value.reason == f.value.reason == "jaw_connect"
    assert e.value.message == f.value.message  # pyserial's words, word for word


def test_the_serial_standin_has_pyserials_names_and_signatures():
    real = pytest.importorskip("serial")
    if not hasattr(real, "Serial"):
        pytest.skip("the 'serial' module here is not pyserial")
    fake = standin.StandinSerialModule()
    assert inspect.signature(fake.Serial) == inspect.signature(real.Serial)
    for name in ("SerialException", "SerialTimeoutException", "PortNotOpenError", "EIGHTBITS", "PARITY_NONE",
                 "STOPBITS_ONE"):
        assert hasattr(real, name), name
    assert issubclass(real.SerialException, OSError) and issubclass(fake.SerialException, OSError)
    assert issubclass(real.SerialTimeoutException, real.SerialException)
    assert (fake.EIGHTBITS, fake.PARITY_NONE, fake.STOPBITS_ONE) == (real.EIGHTBITS, real.PARITY_NONE,
                                                                     real.STOPBITS_ONE)
    methods = _public_methods(standin.StandinSerial)
    assert {"write", "readline", "read", "close", "open", "reset_input_buffer"} <= set(methods)
    for name, f in methods.items():
        assert inspect.signature(f) == inspect.signature(getattr(real.Serial, name)), name
    for prop in ("timeout", "in_waiting"):
        assert isinstance(inspect.getattr_static(real.Serial, prop), property), prop
        assert isinstance(inspect.getattr_static(standin.StandinSerial, prop), property), prop
    with pytest.raises(real.SerialException) as e:
        real.Serial("/dev/roboscope-no-such-jaw", 115200, timeout=0.01)
    with pytest.raises(fake.SerialException) as f:
        fake.Serial("/dev/roboscope-no-such-jaw", 115200, timeout=0.01)
    assert str(e.value) == str(f.value) and e.value.errno == f.value.errno == errno.ENOENT


@pytest.fixture
def real_sdk(monkeypatch):
    """The real dynamixel_sdk, its PortHandler's pyserial replaced by the stand-in, on whose port the
    bytes of Protocol 2.0 reach simulated servos (standin.DynamixelWire)."""
    real = pytest.importorskip("dynamixel_sdk")
    import dynamixel_sdk.port_handler

    clock = Clock()
    bus = standin.StandinDynamixelSDK(clock=clock)
    ser = standin.StandinSerialModule(sleep=lambda s: None)
    monkeypatch.setattr(dynamixel_sdk.port_handler, "serial", ser)

    def servo(closed=CLOSED_T, opened=OPEN_T, **kw):
        s = bus.add_jaw_servo("/dev/ttyUSB0", 1, closed_ticks=closed, open_ticks=opened, **kw)
        ser.attach("/dev/ttyUSB0", standin.DynamixelWire(bus.devices["/dev/ttyUSB0"]))
        return s

    return real, servo, clock


def test_the_crc_is_the_sdks():
    real = pytest.importorskip("dynamixel_sdk")
    import random

    rng = random.Random(7)
    ph = real.PacketHandler(2.0)
    for n in (1, 5, 14, 40):
        data = [rng.randrange(256) for _ in range(n)]
        assert standin.crc16(data) == ph.updateCRC(0, data, n)


def test_the_driver_on_the_real_sdk_down_to_the_bytes(real_sdk):
    real, make_servo, clock = real_sdk
    servo = make_servo(position=2500)
    jaw = DynamixelJaw("/dev/ttyUSB0", closed_ticks=CLOSED_T, open_ticks=OPEN_T, current_limit=150, arm="left",
                       read_period_s=0.0, sdk=real, clock=clock)
    jaw.connect()
    assert jaw.model_number == 1200
    assert servo.table[ADDR_OPERATING_MODE] == 5 and servo.value(ADDR_CURRENT_LIMIT) == 150 and servo.torque_on
    assert servo.value(ADDR_GOAL_POSITION) == 2500
    jaw.command(OPEN)
    clock.advance(1.0)
    assert jaw.read() == pytest.approx(OPEN)
    jaw.command(JAW_SQUEEZE)
    clock.advance(1.0)
    assert servo.value(ADDR_GOAL_POSITION) == CLOSED_T - 200
    assert jaw.read() == pytest.approx(-(150 / 4) * OPEN / 800, abs=1e-3)  # the current bound, ticks rounded
    jaw.hold()
    assert servo.value(ADDR_GOAL_POSITION) == CLOSED_T - 200  # the grasp keeps pressing
    servo.inject_hardware_error(standin.HW_OVERLOAD)
    with pytest.raises(JawError) as e:
        jaw.command(0.2)
    assert e.value.reason == "jaw_hardware_error" and "overload" in e.value.message
    jaw.reboot()
    jaw.connect()
    servo.not_answering = True
    with pytest.raises(JawError) as e:
        jaw.read()
    assert e.value.reason == "jaw_no_answer"
    jaw.close()
    with pytest.raises(JawError) as e:
        jaw.connect()
    assert e.value.reason == "jaw_connect" and "id 1" in e.value.message


def test_negative_ticks_on_the_real_sdk(real_sdk):
    real, make_servo, clock = real_sdk
    servo = make_servo(closed=100, opened=900, position=100)
    servo.obstacle = None
    jaw = DynamixelJaw("/dev/ttyUSB0", closed_ticks=100, open_ticks=900, current_limit=200, read_period_s=0.0,
                       sdk=real, clock=clock)
    jaw.connect()
    jaw.command(JAW_SQUEEZE)
    assert servo.value(ADDR_GOAL_POSITION) == -100
    clock.advance(1.0)
    assert jaw.read() == pytest.approx(JAW_SQUEEZE)


def test_status_packets_byte_stuffing_on_the_real_sdk(real_sdk):
    # the servo stuffs FF FF FD in a status packet's data (FF FF FD FD) and the SDK removes it. The
    # other way, dynamixel_sdk 4.1.0 sends the data unstuffed (txPacket drops addStuffing's longer
    # list); the wire reads a packet by its length, so it takes it. No jaw goal comes near such a
    # value (it needs ticks of the form 0x..FDFFFF).
    real, make_servo, clock = real_sdk
    servo = make_servo()
    port, ph = real.PortHandler("/dev/ttyUSB0"), real.PacketHandler(2.0)
    assert port.openPort() and port.setBaudRate(57600)
    value = -131073  # little-endian FF FF FD FF: the header's bytes inside the data
    assert ph.write4ByteTxRx(port, 1, ADDR_GOAL_POSITION, value & 0xFFFFFFFF) == (real.COMM_SUCCESS, 0)
    assert servo.value(ADDR_GOAL_POSITION) == value
    assert ph.read4ByteTxRx(port, 1, ADDR_GOAL_POSITION) == (value & 0xFFFFFFFF, real.COMM_SUCCESS, 0)
    port.closePort()


def test_the_arduino_driver_on_real_pyserial_over_a_pseudo_terminal():
    serial = pytest.importorskip("serial")
    if not hasattr(serial, "Serial") or not sys.platform.startswith("linux"):
        pytest.skip("needs pyserial and a Linux pseudo-terminal")
    import os
    import threading
    import tty

    master, slave = os.openpty()
    tty.setraw(slave)
    board = standin.SimArduinoJaw(min_us=750, max_us=2000)
    board.reset()
    stop = threading.Event()

    def sketch():  # the board's side of the USB serial line
        import select

        while not stop.is_set():
            if board.output:
                os.write(master, bytes(board.output))
                board.output.clear()
            if select.select([master], [], [], 0.005)[0]:
                board.feed(os.read(master, 256), board.baudrate)

    t = threading.Thread(target=sketch, daemon=True)
    t.start()
    try:
        jaw = ArduinoJaw(os.ttyname(slave), closed_us=1000, open_us=2000, timeout_s=0.3, boot_s=0.5,
                         serial_module=serial)
        jaw.connect()
        jaw.command(OPEN / 2)
        assert board.pulse == 1500 and jaw.read() == pytest.approx(OPEN / 2)
        jaw.command(JAW_SQUEEZE)
        assert board.pulse == 750
        board.not_answering = True
        with pytest.raises(JawError) as e:
            jaw.command(0.0)
        assert e.value.reason == "jaw_no_answer"
        jaw.close()
    finally:
        stop.set()
        t.join(2)
        os.close(master)
        os.close(slave)
