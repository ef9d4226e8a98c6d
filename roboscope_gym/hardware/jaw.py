"""The jaw servos of the real trainer: one interface (`JawDriver`), two drivers, a factory.

The command path gives each tool a jaw target in rad per jaw, from `JAW_SQUEEZE` (a little past
closed, so a closed grasp presses) to ``cfg.tool.jaw_open`` (fully open); 0 is closed. A driver
maps it linearly onto its device's units through a hand calibration (`JawCalibration`: the
device's value with the jaws just closed and fully open) and sends it:

- `DynamixelJaw`: a ROBOTIS X-series servo (XL330, XM430) through dynamixel_sdk, Protocol 2.0,
  in current-based position control (operating mode 5): the servo goes to the goal position with
  its current bounded by Goal Current, so the squeeze beyond closed presses an object with a
  bounded force and the jaws cannot crush. `read` gives the measured angle.
- `ArduinoJaw`: the preliminary setup's hobby servo on an Arduino over USB serial (pyserial),
  with the line protocol and sketch of docs/jaw_servo.md. A hobby servo reports no position:
  `read` gives the last *commanded* angle the sketch acknowledged.
- `NoJaw`: no jaw servo (the arm holds a fixed tool); `read` gives the last commanded angle.

Every failure to talk to a device raises `JawError` (a `HardwareError`) with a `reason`
(``jaw_connect``, ``jaw_no_answer``, ``jaw_hardware_error``, ``jaw_rejected``, ``jaw_comm``,
``jaw_not_connected``), the arm, and a message that says what to check. `make_jaw` builds a driver
from a rig file's jaw section; `validate_jaw_spec` checks such a section without connecting.

A driver is used from one thread (the control loop's). The libraries are imported only when a
driver needs them (``pip install 'roboscope-gym[ur]'``), and both can be passed in instead
(`sdk=`, `serial_module=`): the stand-ins of `roboscope_gym.hardware.standins.jaw` go there.
"""

from __future__ import annotations

import contextlib
import math
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

from roboscope_gym.config import ARM_NAMES, DEFAULT
from roboscope_gym.hardware.errors import HardwareError
from roboscope_gym.hardware.standins.jaw import StandinDynamixelSDK, StandinSerialModule
from roboscope_gym.rcm.target import JAW_SQUEEZE

# dynamixel_sdk and pyserial (the ur extra) are imported where a driver for a real servo is made: the
# stand-ins need neither, and without them a real driver is a clear error

#: rad per jaw, fully open (the twin's `ToolConfig.jaw_open`)
JAW_OPEN = DEFAULT.tool.jaw_open

# X-series control table, Protocol 2.0 (ROBOTIS e-Manual: XL330-M288-T, XM430-W350; docs/jaw_servo.md)
ADDR_OPERATING_MODE = 11  # 1 byte, EEPROM
ADDR_CURRENT_LIMIT = 38  # 2 bytes, EEPROM
ADDR_TORQUE_ENABLE = 64  # 1 byte
ADDR_HARDWARE_ERROR_STATUS = 70  # 1 byte, read only
ADDR_GOAL_CURRENT = 102  # 2 bytes, signed
ADDR_GOAL_POSITION = 116  # 4 bytes, signed
ADDR_PRESENT_POSITION = 132  # 4 bytes, signed, read only
MODE_CURRENT_BASED_POSITION = 5
#: Hardware Error Status bits
HARDWARE_ERRORS = {0x01: "input voltage", 0x04: "overheating", 0x08: "motor encoder",
                   0x10: "electrical shock", 0x20: "overload"}
TICKS_PER_TURN = 4096
#: baud rates that both an X-series servo (Baud Rate, address 8) and the SDK's PortHandler take
DYNAMIXEL_BAUDRATES = (9600, 57600, 115200, 1000000, 2000000, 3000000, 4000000)
#: the Arduino core's usual rates (an Uno's 16 MHz clock makes 250000, 500000, 1000000 exact)
ARDUINO_BAUDRATES = (9600, 19200, 38400, 57600, 115200, 230400, 250000, 500000, 1000000, 2000000)
#: the pulse widths a hobby servo takes (us)
PULSE_RANGE_US = (500, 2500)

DRIVERS = ("dynamixel", "arduino", "standin_dynamixel", "standin_arduino", "none")
INSTALL_HINT = "pip install 'roboscope-gym[ur]'"


class JawError(HardwareError):
    """A jaw servo failed or cannot be used (see `HardwareError`: reason, message, arm)."""


@runtime_checkable
class JawDriver(Protocol):
    """One tool's jaw servo. Angles are rad per jaw: 0 closed, `JAW_OPEN` fully open, below 0 (down
    to `JAW_SQUEEZE`) the squeeze of a closed grasp. Every method raises `JawError` when the device
    fails; `command` and `read` are called every control tick (125 Hz) and stay short."""

    #: "left", "right" or None
    arm: str | None
    #: whether `read` is a measurement (False: the last commanded angle)
    measured: bool

    def connect(self) -> None:
        """Open the port and configure the servo; JawError("jaw_connect", ...) when it cannot."""

    def command(self, angle_rad: float) -> None:
        """Send a jaw target (rad per jaw), clamped to [JAW_SQUEEZE, JAW_OPEN]."""

    def read(self) -> float:
        """The jaw angle (rad per jaw): measured, or the last commanded one (`measured`)."""

    def hold(self) -> None:
        """Stop the jaws where they are (keeping a grasp's press)."""

    def close(self) -> None:
        """Close the port; the servo keeps holding its last target (see each driver)."""


@dataclass(frozen=True)
class JawCalibration:
    """The linear map between the jaw angle (rad per jaw) and a device's units (servo ticks, pulse
    microseconds): `closed` at angle 0, `open` at `jaw_open`, and on past `closed` for the squeeze
    (angles below 0). Targets are clamped to [`squeeze`, `jaw_open`], so the squeeze goes past
    closed by at most ``|squeeze| / jaw_open`` of the closed-open span."""

    closed: float
    open: float
    jaw_open: float = JAW_OPEN
    squeeze: float = JAW_SQUEEZE

    def __post_init__(self) -> None:
        if self.closed == self.open:
            raise ValueError(f"jaw calibration: closed and open are both {self.closed}")
        if not (self.jaw_open > 0 and self.squeeze <= 0):
            raise ValueError(f"jaw calibration: jaw_open {self.jaw_open} must be > 0, squeeze {self.squeeze} <= 0")

    def clamp(self, angle: float) -> float:
        return min(max(angle, self.squeeze), self.jaw_open)

    def to_device(self, angle: float) -> float:
        """The device value of a jaw target (rad per jaw), the target clamped first."""
        return self.closed + (self.open - self.closed) * self.clamp(angle) / self.jaw_open

    def to_angle(self, value: float) -> float:
        """The jaw angle (rad per jaw) of a device value, not clamped (a squeezed jaw reads < 0)."""
        return (value - self.closed) * self.jaw_open / (self.open - self.closed)

    @property
    def closing(self) -> int:
        """The sign of the device's units toward closed (+1 or -1)."""
        return 1 if self.closed > self.open else -1

    @property
    def press(self) -> float:
        """How far past `closed` the full squeeze goes, in device units (>= 0)."""
        return abs(self.to_device(self.squeeze) - self.closed)


def _signed32(value: int) -> int:
    value &= 0xFFFFFFFF
    return value - (1 << 32) if value & 0x80000000 else value


def _import_dynamixel_sdk():
    try:
        import dynamixel_sdk  # deferred: dynamixel_sdk is optional (the ur extra); only a Dynamixel jaw needs it
    except ImportError as e:
        raise ImportError("the Dynamixel jaw driver needs dynamixel_sdk (ROBOTIS' DynamixelSDK): "
                          f"{INSTALL_HINT}") from e
    return dynamixel_sdk


def _import_serial():
    try:
        import serial  # deferred: pyserial is optional (the ur extra); only the Arduino jaw needs it
    except ImportError as e:
        raise ImportError(f"the Arduino jaw driver needs pyserial: {INSTALL_HINT}") from e
    if not hasattr(serial, "Serial"):
        raise ImportError("the 'serial' module found is not pyserial (another package on PyPI is named 'serial'): "
                          f"pip uninstall serial, then {INSTALL_HINT}")
    return serial


class DynamixelJaw:
    """A ROBOTIS X-series servo (XL330, XM430) through dynamixel_sdk, Protocol 2.0.

    `connect` opens `device` at `baudrate`, pings `servo_id`, puts the servo in current-based
    position control (mode 5) with Current Limit and Goal Current = `current_limit` (the servo's
    units: 1 mA on an XL330, 2.69 mA on an XM430), sets the goal to where the jaws are and turns
    the torque on. The EEPROM items (mode, current limit) are written only when they differ, with
    the torque off; a servo already configured and holding keeps its torque and goal (a reconnect
    does not drop what the jaws hold).

    `command` writes Goal Position (one packet, ~5 ms at 57600 baud, ~0.3 ms at 1 Mbps) only when
    the target's tick changes. `read` reads Present Position at most every `read_period_s` (s) and
    returns the last value read in between (0: every call). Both check every status packet: no
    answer (the SDK's packet timeout, ~36 ms at 57600 baud) raises ``jaw_no_answer``, the alert bit
    ``jaw_hardware_error`` (with the Hardware Error Status bits named). `close` leaves the torque
    on: the servo keeps its last goal while powered, so an object held stays held (the jaws are
    back-drivable with the torque off); `torque_off` releases them on purpose."""

    measured = True

    def __init__(self, device: str, *, closed_ticks: int, open_ticks: int, current_limit: int, servo_id: int = 1,
                 baudrate: int = 57600, arm: str | None = None, read_period_s: float = 0.02, protocol: float = 2.0,
                 jaw_open: float = JAW_OPEN, squeeze: float = JAW_SQUEEZE, sdk: Any = None,
                 clock: Callable[[], float] = time.monotonic):
        if protocol != 2.0:
            raise ValueError("the Dynamixel jaw driver speaks Protocol 2.0 (the X-series control table), not "
                             f"{protocol}")
        self.sdk = _import_dynamixel_sdk() if sdk is None else sdk
        self.device, self.servo_id, self.baudrate = device, int(servo_id), int(baudrate)
        self.current_limit = int(current_limit)
        self.calibration = JawCalibration(float(closed_ticks), float(open_ticks), jaw_open, squeeze)
        self.arm = arm
        self.read_period_s = float(read_period_s)
        self.protocol = protocol
        self.clock = clock
        self.model_number: int | None = None
        # dynamixel_sdk's PortHandler and PacketHandler once connected (the SDK has no types)
        self._port: Any = None
        self._packet: Any = None
        self._goal: int | None = None  # the goal position last written (ticks)
        self._present: int | None = None  # the present position last read (ticks)
        self._read_at = -math.inf

    @property
    def _who(self) -> str:
        return f"the jaw servo (Dynamixel id {self.servo_id} on {self.device} at {self.baudrate} baud)"

    @property
    def goal_ticks(self) -> int | None:
        """The goal position last written (ticks), None before `connect`."""
        return self._goal

    # -- connection --------------------------------------------------------------------------
    def connect(self) -> None:
        if self._port is not None:
            return
        port = self.sdk.PortHandler(self.device)
        try:
            opened = port.openPort()
            rate_ok = opened and port.setBaudRate(self.baudrate)
        except Exception as e:  # pyserial's SerialException (no such device, no permission, busy)
            raise JawError("jaw_connect", f"cannot open {self.device} for the jaw servo (Dynamixel id "
                                          f"{self.servo_id}): "
                           f"{e}. Check that the USB adapter (U2D2) is plugged in and the device name is right "
                           "(ls /dev/serial/by-id), that this user may open it (the dialout group), and that no "
                           "other program (Dynamixel Wizard) holds it", self.arm) from e
        if not opened or not rate_ok:
            raise JawError("jaw_connect", f"cannot open {self.device} at {self.baudrate} baud for the jaw servo "
                           f"(Dynamixel id {self.servo_id}): the port refused the rate", self.arm)
        self._port = port
        self._packet = self.sdk.PacketHandler(self.protocol)
        try:
            self._configure()
        except JawError as e:
            self._close_port()
            if e.reason != "jaw_no_answer":
                raise
            raise JawError("jaw_connect", f"no servo answered at Dynamixel id {self.servo_id} on {self.device} at "
                           f"{self.baudrate} baud. Check the servo's own power supply (the U2D2 gives none), "
                           "the cable between the U2D2 and the servo, and the servo's id and baud rate (a scan in "
                           "Dynamixel Wizard finds them; the factory setting is id 1 at 57600 baud)", self.arm) from e
        except BaseException:
            self._close_port()
            raise

    def _configure(self) -> None:
        model, result, error = self._call("ping", self._packet.ping, self._port, self.servo_id)
        self._check("ping", result, error)
        self.model_number = model
        mode = self._read(1, ADDR_OPERATING_MODE, "Operating Mode")
        limit = self._read(2, ADDR_CURRENT_LIMIT, "Current Limit")
        torque = self._read(1, ADDR_TORQUE_ENABLE, "Torque Enable")
        if mode != MODE_CURRENT_BASED_POSITION or limit != self.current_limit:
            torque = 0
            self._write(1, ADDR_TORQUE_ENABLE, 0, "torque off (to write the EEPROM)")
            if mode != MODE_CURRENT_BASED_POSITION:
                self._write(1, ADDR_OPERATING_MODE, MODE_CURRENT_BASED_POSITION,
                            "operating mode 5 (current-based position control)")
            if limit != self.current_limit:
                self._write(2, ADDR_CURRENT_LIMIT, self.current_limit,
                            f"current limit {self.current_limit} (the XL330's largest is 1750, the XM430's 1193)")
        self._write(2, ADDR_GOAL_CURRENT, self.current_limit, f"goal current {self.current_limit}")
        if torque:  # configured and holding: keep its goal (a grasp's press)
            self._goal = _signed32(self._read(4, ADDR_GOAL_POSITION, "Goal Position"))
        else:  # no jump when the torque comes on
            self._goal = self._read_present()
            self._write(4, ADDR_GOAL_POSITION, self._goal, "goal position (where the jaws are)")
            self._write(1, ADDR_TORQUE_ENABLE, 1, "torque on")

    def close(self) -> None:
        """Close the port. The torque stays on: the servo keeps its last goal while it is powered."""
        self._close_port()

    def _close_port(self) -> None:
        port, self._port = self._port, None
        if port is not None:
            with contextlib.suppress(Exception):
                port.closePort()
        self._present, self._read_at = None, -math.inf

    # -- the tick ----------------------------------------------------------------------------
    def command(self, angle_rad: float) -> None:
        angle = float(angle_rad)
        if not math.isfinite(angle):
            raise ValueError(f"{self.arm or ''} jaw target must be a finite angle (rad), got {angle_rad!r}")
        ticks = round(self.calibration.to_device(angle))
        if ticks == self._goal:
            return
        self._write(4, ADDR_GOAL_POSITION, ticks, f"goal position {ticks}")
        self._goal = ticks

    def read(self) -> float:
        now = self.clock()
        if self._present is None or now - self._read_at >= self.read_period_s:
            self._present = self._read_present()
            self._read_at = now
        return self.calibration.to_angle(self._present)

    def hold(self) -> None:
        """Goal = present position, read now. If the last goal lay further toward closed (a grasp
        pressing, or the jaws closing), the goal stays up to one squeeze (`JawCalibration.press`)
        past where the jaws are: a grasp keeps pressing (bounded by the current limit), closing jaws
        stop within that much."""
        present = self._read_present()
        goal = present
        cal = self.calibration
        if self._goal is not None:
            ahead = (self._goal - present) * cal.closing
            if ahead > 0:
                goal = present + cal.closing * round(min(ahead, cal.press))
        if goal != self._goal:
            self._write(4, ADDR_GOAL_POSITION, goal, f"goal position {goal} (hold)")
            self._goal = goal

    # -- for calibration and recovery --------------------------------------------------------
    def present_ticks(self) -> int:
        """Present Position now (ticks): what to note as closed_ticks / open_ticks."""
        return self._read_present()

    def torque_off(self) -> None:
        """Torque off: the jaws go limp (they can be moved by hand) and drop what they hold."""
        self._write(1, ADDR_TORQUE_ENABLE, 0, "torque off")

    def reboot(self) -> None:
        """The Reboot instruction: clears a hardware error (the torque comes back off); call
        `connect` again afterwards. Check first why the error came (docs/jaw_servo.md)."""
        port = self._need_port()
        # the status byte still carries the hardware error being cleared: only the answer counts
        result, _error = self._call("reboot", self._packet.reboot, port, self.servo_id)
        self._close_port()
        if result != self.sdk.COMM_SUCCESS:
            raise JawError("jaw_no_answer", f"{self._who} did not answer the reboot: "
                           f"{self._packet.getTxRxResult(result)}", self.arm)

    # -- packets -----------------------------------------------------------------------------
    def _need_port(self):
        if self._port is None:
            raise JawError("jaw_not_connected", f"{self._who} is not connected: call connect() first", self.arm)
        return self._port

    def _read_present(self) -> int:
        return _signed32(self._read(4, ADDR_PRESENT_POSITION, "Present Position"))

    def _read(self, size: int, address: int, what: str) -> int:
        port = self._need_port()
        fn = {1: self._packet.read1ByteTxRx, 2: self._packet.read2ByteTxRx, 4: self._packet.read4ByteTxRx}[size]
        value, result, error = self._call(f"reading {what}", fn, port, self.servo_id, address)
        self._check(f"reading {what}", result, error)
        return int(value)

    def _write(self, size: int, address: int, value: int, what: str) -> None:
        port = self._need_port()
        fn = {1: self._packet.write1ByteTxRx, 2: self._packet.write2ByteTxRx, 4: self._packet.write4ByteTxRx}[size]
        result, error = self._call(f"writing {what}", fn, port, self.servo_id, address,
                                   int(value) & ((1 << (8 * size)) - 1))
        self._check(f"writing {what}", result, error)

    def _call(self, what: str, fn, *args):
        try:
            return fn(*args)
        except Exception as e:  # pyserial raises when the adapter is gone
            raise JawError("jaw_comm", f"the port {self.device} failed while {what} for {self._who}: {e}. "
                           "The USB cable may be out: plug it back and connect again", self.arm) from e

    def _check(self, what: str, result: int, error: int) -> None:
        sdk = self.sdk
        if result != sdk.COMM_SUCCESS:
            text = self._packet.getTxRxResult(result)
            if result == sdk.COMM_RX_TIMEOUT:
                raise JawError("jaw_no_answer", f"{self._who} did not answer ({what}: {text}). Check the servo's "
                               "power supply and its cable, and that nothing else uses the port", self.arm)
            raise JawError("jaw_comm", f"talking to {self._who} failed ({what}: {text}). Check the cable and the "
                           "power supply; another program on the same port garbles the packets", self.arm)
        if error & sdk.ERRBIT_ALERT:
            raise self._hardware_error(what)
        if error:
            raise JawError("jaw_rejected", f"{self._who} rejected {what}: {self._packet.getRxPacketError(error)}",
                           self.arm)

    def _hardware_error(self, what: str) -> JawError:
        try:
            bits, result, _ = self._packet.read1ByteTxRx(self._port, self.servo_id, ADDR_HARDWARE_ERROR_STATUS)
        except Exception:  # noqa: BLE001 - a servo that does not answer has no status to name
            result = None
        if result == self.sdk.COMM_SUCCESS:
            names = [name for bit, name in HARDWARE_ERRORS.items() if bits & bit] or ["unknown"]
            status = f"{' and '.join(names)} (Hardware Error Status {bits:#04x})"
        else:
            status = "its Hardware Error Status could not be read"
        return JawError("jaw_hardware_error", f"{self._who} reports a hardware error while {what}: {status}. The "
                        "servo switches its torque off on it. Free the jaws, let the servo cool, check its supply "
                        "voltage and the current limit, then reboot it (power-cycle it, or DynamixelJaw.reboot()) "
                        "and connect again", self.arm)


class ArduinoJaw:
    """The preliminary setup's hobby servo on an Arduino over USB serial (pyserial).

    The line protocol (docs/jaw_servo.md, ASCII, lines end in LF; the sketch answers with CR LF):
    ``J <us>`` sets the servo pulse width (us) and is answered ``OK <us>``; ``Q`` asks for the pulse
    width (``OK <us>``, ``OK 0`` before the first J); a pulse outside the sketch's MIN_US..MAX_US is
    answered ``ERR range``. `connect` opens the port, waits up to `boot_s` (s) for the sketch's
    ``READY`` (opening the port resets an Uno or Nano; 0 for a board that does not reset), then
    asks Q. `command` sends J only when the pulse (whole us) changes and waits for the OK, at most
    `timeout_s` (s): no answer raises ``jaw_no_answer``.

    A hobby servo reports no position: `read` returns the angle of the last pulse the sketch
    acknowledged (NaN before there is one), a commanded, not a measured, angle (`measured` is
    False). `hold` sends nothing: the servo is already going to its last pulse and nothing tells
    where it is. `close` closes the port; the sketch keeps the last pulse, so a grasp holds while
    the Arduino is powered. The squeeze goes `squeeze_us` past `closed_us` (default: the linear
    map's); a hobby servo has no current limit, only its stall torque and the sketch's MIN_US /
    MAX_US bound it (docs/jaw_servo.md)."""

    measured = False

    def __init__(self, device: str, *, closed_us: int, open_us: int, baudrate: int = 115200, arm: str | None = None,
                 timeout_s: float = 0.05, boot_s: float = 2.0, squeeze_us: int | None = None,
                 jaw_open: float = JAW_OPEN, squeeze: float = JAW_SQUEEZE, serial_module: Any = None,
                 clock: Callable[[], float] = time.monotonic):
        self.serial = _import_serial() if serial_module is None else serial_module
        self.device, self.baudrate = device, int(baudrate)
        span = abs(open_us - closed_us)
        if squeeze_us is not None:
            squeeze = max(squeeze, -float(squeeze_us) * jaw_open / span) if span else squeeze
        self.calibration = JawCalibration(float(closed_us), float(open_us), jaw_open, squeeze)
        self.arm = arm
        self.timeout_s, self.boot_s = float(timeout_s), float(boot_s)
        self.clock = clock
        self._ser = None
        self._pulse: int | None = None  # the pulse last acknowledged (us)
        self._angle = math.nan

    @property
    def _who(self) -> str:
        return f"the Arduino jaw on {self.device} at {self.baudrate} baud"

    @property
    def pulse_us(self) -> int | None:
        """The pulse width last acknowledged (us); None before any (or 0 from Q: no pulse yet)."""
        return self._pulse

    def connect(self) -> None:
        if self._ser is not None:
            return
        try:
            ser = self.serial.Serial(self.device, self.baudrate, timeout=self.timeout_s, write_timeout=self.timeout_s)
        except Exception as e:  # SerialException: no such device, no permission, busy; ValueError: bad settings
            raise JawError("jaw_connect", f"cannot open {self.device} for the Arduino jaw: {e}. Check that the "
                           "Arduino is plugged in and the device name is right (ls /dev/serial/by-id), that this "
                           "user may open it (the dialout group), and that the Arduino IDE's serial monitor is "
                           "closed", self.arm) from e
        self._ser = ser
        try:
            deadline = self.clock() + self.boot_s
            while self.clock() < deadline:
                if ser.readline().strip() == b"READY":
                    break
            self._pulse = self._exchange("Q", "the query Q")
        except JawError as e:
            self._close_port()
            if e.reason != "jaw_no_answer":
                raise
            raise JawError("jaw_connect", f"{self._who} does not answer: check that it runs the jaw sketch of "
                           f"docs/jaw_servo.md at {self.baudrate} baud (the sketch's BAUD) and the USB cable",
                           self.arm) from e
        except BaseException:
            self._close_port()
            raise
        self._angle = self.calibration.to_angle(self._pulse) if self._pulse else math.nan

    def command(self, angle_rad: float) -> None:
        angle = float(angle_rad)
        if not math.isfinite(angle):
            raise ValueError(f"{self.arm or ''} jaw target must be a finite angle (rad), got {angle_rad!r}")
        us = round(self.calibration.to_device(angle))
        if us == self._pulse:
            return
        got = self._exchange(f"J {us}", f"the pulse J {us}")
        if got != us:
            raise JawError("jaw_comm", f"{self._who} acknowledged {got} us for J {us}: is it the jaw sketch of "
                           "docs/jaw_servo.md?", self.arm)
        self._pulse = us
        self._angle = self.calibration.to_angle(us)

    def read(self) -> float:
        """The last acknowledged (commanded) angle, rad per jaw; NaN before the first."""
        self._need_port()
        return self._angle

    def hold(self) -> None:
        """Nothing to send: the servo holds its last pulse (its position is not known here)."""
        self._need_port()

    def close(self) -> None:
        """Close the port; the sketch keeps the last pulse while the Arduino is powered."""
        self._close_port()

    def _close_port(self) -> None:
        ser, self._ser = self._ser, None
        if ser is not None:
            with contextlib.suppress(Exception):
                ser.close()

    def _need_port(self):
        if self._ser is None:
            raise JawError("jaw_not_connected", f"{self._who} is not connected: call connect() first", self.arm)
        return self._ser

    def _exchange(self, line: str, what: str) -> int:
        """Send one line, wait for one answer line; the pulse width of its OK."""
        ser = self._need_port()
        try:
            ser.reset_input_buffer()  # a late answer to an earlier line must not pass for this one's
            ser.write((line + "\n").encode("ascii"))
            reply = ser.readline()
        except Exception as e:  # pyserial raises when the board is gone
            raise JawError("jaw_comm", f"the port {self.device} failed sending {what} to {self._who}: {e}. The USB "
                           "cable may be out: plug it back and connect again", self.arm) from e
        if not reply:
            raise JawError("jaw_no_answer", f"{self._who} did not answer {what} within {self.timeout_s:g} s: check the "
                           "USB cable and that the board runs the jaw sketch", self.arm)
        text = reply.decode("ascii", errors="replace").strip()
        if not reply.endswith(b"\n"):
            raise JawError("jaw_no_answer", f"{self._who} answered {what} only in part ({text!r}) within "
                           f"{self.timeout_s:g} s", self.arm)
        if text.startswith("ERR"):
            raise JawError("jaw_rejected", f"{self._who} rejected {what}: {text!r}. The pulse must lie inside the "
                           "sketch's MIN_US..MAX_US: set them to cover closed_us less the squeeze to open_us",
                           self.arm)
        parts = text.split()
        if len(parts) != 2 or parts[0] != "OK" or not parts[1].isdigit():
            raise JawError("jaw_comm", f"{self._who} answered {what} with {text!r}: not the jaw sketch's OK <us> "
                           "(another sketch, or another baud rate?)", self.arm)
        return int(parts[1])


class NoJaw:
    """No jaw servo: `command` keeps the target (clamped) and `read` returns it (NaN before the
    first), so the rest of the system runs unchanged; nothing is sent anywhere."""

    measured = False

    def __init__(self, arm: str | None = None, jaw_open: float = JAW_OPEN, squeeze: float = JAW_SQUEEZE):
        self.arm = arm
        self.calibration = JawCalibration(0.0, jaw_open, jaw_open, squeeze)
        self._angle = math.nan

    def connect(self) -> None:
        pass

    def command(self, angle_rad: float) -> None:
        angle = float(angle_rad)
        if not math.isfinite(angle):
            raise ValueError(f"{self.arm or ''} jaw target must be a finite angle (rad), got {angle_rad!r}")
        self._angle = self.calibration.clamp(angle)

    def read(self) -> float:
        return self._angle

    def hold(self) -> None:
        pass

    def close(self) -> None:
        pass


# ---------------------------------------------------------------------------------------------
# rig file sections
# ---------------------------------------------------------------------------------------------

_DYNAMIXEL_DEFAULTS: dict[str, Any] = {"baudrate": 57600, "id": 1, "read_period_s": 0.02, "protocol": 2.0}
_ARDUINO_DEFAULTS: dict[str, Any] = {"baudrate": 115200, "timeout_s": 0.05, "boot_s": 2.0, "squeeze_us": None}
_DEFAULTS: dict[str, dict[str, Any]] = {
    "dynamixel": _DYNAMIXEL_DEFAULTS,
    "standin_dynamixel": {**_DYNAMIXEL_DEFAULTS, "device": "standin", "closed_ticks": 2100, "open_ticks": 2900,
                          "current_limit": 200},
    "arduino": _ARDUINO_DEFAULTS,
    "standin_arduino": {**_ARDUINO_DEFAULTS, "device": "standin", "closed_us": 1000, "open_us": 2000, "boot_s": 0.0},
    "none": {},
}
_REQUIRED = {"dynamixel": ("device", "closed_ticks", "open_ticks", "current_limit"),
             "arduino": ("device", "closed_us", "open_us")}


def validate_jaw_spec(spec: Mapping[str, Any], arm: str) -> dict[str, Any]:
    """Check one arm's jaw section of a rig file without connecting; the section with its
    defaults filled in. Raises ValueError naming the key, the bad value and what is allowed.

    Keys: ``driver`` (one of `DRIVERS`); for ``dynamixel``: device, closed_ticks, open_ticks,
    current_limit (required), baudrate (57600), id (1), read_period_s (0.02), protocol (2.0); for
    ``arduino``: device, closed_us, open_us (required), baudrate (115200), timeout_s (0.05),
    boot_s (2.0), squeeze_us (the linear map's). The stand-ins take the same keys, all optional."""
    if arm not in ARM_NAMES:
        raise ValueError(f"jaw spec: arm {arm!r} is not one of {ARM_NAMES}")
    where = f"{arm} jaw"
    if not isinstance(spec, Mapping):
        raise ValueError(f"{where}: the jaw section must be a table of keys, got {type(spec).__name__} {spec!r}")
    if "driver" not in spec:
        raise ValueError(f"{where}: key 'driver' is missing: one of {', '.join(DRIVERS)}")
    driver = spec["driver"]
    if driver not in DRIVERS:
        raise ValueError(f"{where}: key 'driver' = {driver!r} is not a jaw driver: one of {', '.join(DRIVERS)}")
    defaults = _DEFAULTS[driver]
    allowed = {"driver", *defaults, *_REQUIRED.get(driver, ())}
    unknown = sorted(set(spec) - allowed)
    if unknown:
        raise ValueError(f"{where}: unknown key{'s' if len(unknown) > 1 else ''} {', '.join(map(repr, unknown))} for "
                         f"driver {driver!r}: it takes {', '.join(sorted(allowed))}")
    missing = [k for k in _REQUIRED.get(driver, ()) if k not in spec]
    if missing:
        raise ValueError(f"{where}: driver {driver!r} needs key{'s' if len(missing) > 1 else ''} "
                         f"{', '.join(map(repr, missing))} (calibration: docs/jaw_servo.md)")
    out = {**defaults, **spec}
    if driver in ("dynamixel", "standin_dynamixel"):
        _check_dynamixel(where, out)
    elif driver in ("arduino", "standin_arduino"):
        _check_arduino(where, out)
    return out


def _bad(where: str, key: str, value: Any, allowed: str) -> ValueError:
    return ValueError(f"{where}: key {key!r} = {value!r}: {allowed}")


def _int(where: str, spec: dict, key: str, lo: int, hi: int, what: str) -> int:
    v = spec[key]
    if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi:
        raise _bad(where, key, v, f"must be an integer in {lo}..{hi} ({what})")
    return v


def _number(where: str, spec: dict, key: str, lo: float, hi: float, what: str, open_lo: bool = False) -> float:
    v = spec[key]
    ok = not isinstance(v, bool) and isinstance(v, (int, float)) and math.isfinite(v)
    if not ok or not (lo < v if open_lo else lo <= v) or v > hi:
        raise _bad(where, key, v, f"must be a number in {'(' if open_lo else '['}{lo:g}, {hi:g}] ({what})")
    return float(v)


def _device(where: str, spec: dict) -> None:
    v = spec["device"]
    if not isinstance(v, str) or not v.strip():
        raise _bad(where, "device", v, "must name the serial device, e.g. '/dev/ttyUSB0' or a /dev/serial/by-id/ path")


def _check_dynamixel(where: str, s: dict) -> None:
    _device(where, s)
    _int(where, s, "id", 0, 252, "the servo's Dynamixel id")
    if s["baudrate"] not in DYNAMIXEL_BAUDRATES or isinstance(s["baudrate"], bool):
        raise _bad(where, "baudrate", s["baudrate"], "an X-series servo and the SDK take "
                   + ", ".join(map(str, DYNAMIXEL_BAUDRATES)) + " (the factory setting is 57600)")
    closed = _int(where, s, "closed_ticks", 0, TICKS_PER_TURN - 1, "Present Position with the jaws just closed")
    opened = _int(where, s, "open_ticks", 0, TICKS_PER_TURN - 1, "Present Position with the jaws fully open")
    if closed == opened:
        raise _bad(where, "open_ticks", opened, "equals closed_ticks: the jaws need two different positions "
                   "(calibrate them: docs/jaw_servo.md)")
    reach = round(JawCalibration(closed, opened).to_device(JAW_SQUEEZE))
    if not 0 <= reach <= TICKS_PER_TURN - 1:
        raise _bad(where, "closed_ticks", closed, f"the squeeze goes on to tick {reach}, outside 0..4095: after "
                                                  "power-on "
                   "the servo reports its position within one turn, so turn the horn on its spline (or set Homing "
                   "Offset) to put the jaws' range inside the turn and calibrate again")
    _int(where, s, "current_limit", 1, 2047, "Current Limit in the servo's units: 1 mA on an XL330 (at most 1750), "
         "2.69 mA on an XM430 (at most 1193)")
    _number(where, s, "read_period_s", 0.0, 1.0, "s between reads of Present Position; 0 reads every call")
    if s["protocol"] != 2.0:
        raise _bad(where, "protocol", s["protocol"], "the driver speaks Protocol 2.0 only")


def _check_arduino(where: str, s: dict) -> None:
    _device(where, s)
    if s["baudrate"] not in ARDUINO_BAUDRATES or isinstance(s["baudrate"], bool):
        raise _bad(where, "baudrate", s["baudrate"], "one of " + ", ".join(map(str, ARDUINO_BAUDRATES))
                   + " (the sketch's BAUD; 115200 by default)")
    lo, hi = PULSE_RANGE_US
    closed = _int(where, s, "closed_us", lo, hi, "the pulse width (us) with the jaws just closed")
    opened = _int(where, s, "open_us", lo, hi, "the pulse width (us) with the jaws fully open")
    if closed == opened:
        raise _bad(where, "open_us", opened, "equals closed_us: the jaws need two different pulse widths "
                   "(calibrate them: docs/jaw_servo.md)")
    linear = round(JawCalibration(closed, opened).press)
    if s["squeeze_us"] is None:
        s["squeeze_us"] = linear
    squeeze = _int(where, s, "squeeze_us", 0, linear, "us past closed_us for the squeeze, at most the linear map's "
                   "squeeze")
    reach = closed + squeeze * (1 if closed > opened else -1)
    if not lo <= reach <= hi:
        raise _bad(where, "squeeze_us", squeeze, f"the squeeze goes on to {reach} us, outside {lo}..{hi} us")
    _number(where, s, "timeout_s", 0.0, 1.0, "s to wait for the sketch's answer", open_lo=True)
    _number(where, s, "boot_s", 0.0, 10.0, "s to wait for the sketch's READY after opening the port")


def make_jaw(spec: Mapping[str, Any], arm: str, sdk: Any = None, serial_module: Any = None) -> JawDriver:
    """The jaw driver of one arm's rig-file section (`validate_jaw_spec`), not yet connected.

    `sdk` / `serial_module` replace dynamixel_sdk / pyserial (for the real drivers: imported when
    None). ``standin_dynamixel`` and ``standin_arduino`` run the real drivers on the stand-ins of
    `roboscope_gym.hardware.standins.jaw` (built here when none is passed, with a servo or board
    whose jaws meet at the closed calibration; the driver's ``sdk`` / ``serial`` attribute is the
    stand-in, for fault injection)."""
    s = validate_jaw_spec(spec, arm)
    driver = s["driver"]
    if driver == "none":
        return NoJaw(arm)
    if driver in ("dynamixel", "standin_dynamixel"):
        if driver == "standin_dynamixel":
            sdk = StandinDynamixelSDK() if sdk is None else sdk
            device = sdk.devices.get(s["device"])
            if device is None or s["id"] not in device.servos:
                sdk.add_jaw_servo(s["device"], s["id"], baudrate=s["baudrate"], closed_ticks=s["closed_ticks"],
                                  open_ticks=s["open_ticks"])
        return DynamixelJaw(s["device"], closed_ticks=s["closed_ticks"], open_ticks=s["open_ticks"],
                            current_limit=s["current_limit"], servo_id=s["id"], baudrate=s["baudrate"], arm=arm,
                            read_period_s=s["read_period_s"], protocol=s["protocol"], sdk=sdk)
    if driver == "standin_arduino":
        serial_module = StandinSerialModule() if serial_module is None else serial_module
        if s["device"] not in serial_module.boards:
            serial_module.add_jaw_board(s["device"], closed_us=s["closed_us"], open_us=s["open_us"],
                                        squeeze_us=s["squeeze_us"], baudrate=s["baudrate"])
    return ArduinoJaw(s["device"], closed_us=s["closed_us"], open_us=s["open_us"], baudrate=s["baudrate"], arm=arm,
                      timeout_s=s["timeout_s"], boot_s=s["boot_s"], squeeze_us=s["squeeze_us"],
                      serial_module=serial_module)
