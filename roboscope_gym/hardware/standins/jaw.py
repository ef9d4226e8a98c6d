"""Stand-ins for the jaw servos' libraries: `dynamixel_sdk` (4.x) and `serial` (pyserial 3.5).

Each stand-in is an object that passes where the real module goes (``DynamixelJaw(sdk=...)``,
``ArduinoJaw(serial_module=...)``): the names, signatures and return conventions the drivers use
are the real libraries' (tests/hardware/test_jaw.py compares them with the installed libraries when those
are importable). Behind them a simulated device answers:

- `StandinDynamixelSDK`: ``PortHandler`` / ``PacketHandler(2.0)`` over simulated serial devices,
  each with `SimXServo` s on it: an X-series servo (XL330-M288 or XM430-W350) with its control
  table (the items the jaw driver uses, their sizes, ranges, read-only and EEPROM rules), motion
  toward the goal at a finite speed, the current bound of current-based position control against
  an object between the jaws (`SimXServo.press_on`), and faults: a servo that does not answer, a
  hardware error (overload, overheating, ...), a port that cannot be opened, a cable pulled out.
- `StandinSerialModule`: ``Serial(port, baudrate, timeout=...)`` with `SimArduinoJaw` boards that
  play the sketch of docs/jaw_servo.md (the ``J <us>`` / ``Q`` line protocol), with faults: a board
  that does not answer, one that answers garbage, a port that cannot be opened, a pulled cable.
- `DynamixelWire`: the bytes of Protocol 2.0 (header, CRC, stuffing) to and from the servos of a
  `SimDevice`, as a board of `StandinSerialModule`: with it in place of the pyserial that
  dynamixel_sdk's PortHandler opens, the *real* SDK runs on the simulated servos.

What is simplified: a timed-out packet or line returns at once in the Dynamixel stand-in (the real
SDK waits its packet timeout, ~36 ms at 57600 baud; the time the real one would have waited is
added up in `SimDevice.waited_s`); the Serial stand-in does wait its timeout (with the module's
``sleep``). The servo moves at a constant speed (no acceleration profile); an object is a linear
spring; `StandinDynamixelSDK` models nothing below the packet (no bytes: `DynamixelWire` does),
and a host at another baud rate than the servo's simply gets no answer.
"""

from __future__ import annotations

import errno as _errno
import math
import os
import time
from collections.abc import Callable
from typing import Any

# ---------------------------------------------------------------------------------------------
# dynamixel_sdk's constants (robotis_def.py, protocol2_packet_handler.py; same values in 3.x and 4.x)
# ---------------------------------------------------------------------------------------------

BROADCAST_ID = 0xFE
MAX_ID = 0xFC
COMM_SUCCESS = 0
COMM_PORT_BUSY = -1000
COMM_TX_FAIL = -1001
COMM_RX_FAIL = -1002
COMM_TX_ERROR = -2000
COMM_RX_WAITING = -3000
COMM_RX_TIMEOUT = -3001
COMM_RX_CORRUPT = -3002
COMM_NOT_AVAILABLE = -9000
ERRNUM_RESULT_FAIL = 1
ERRNUM_INSTRUCTION = 2
ERRNUM_CRC = 3
ERRNUM_DATA_RANGE = 4
ERRNUM_DATA_LENGTH = 5
ERRNUM_DATA_LIMIT = 6
ERRNUM_ACCESS = 7
ERRBIT_ALERT = 128

#: the names of the real module that `StandinDynamixelSDK` provides (the rest of it is the
#: stand-in's own controls: add_servo, servo, ...)
SDK_NAMES = (
    "BROADCAST_ID", "MAX_ID", "COMM_SUCCESS", "COMM_PORT_BUSY", "COMM_TX_FAIL", "COMM_RX_FAIL", "COMM_TX_ERROR",
    "COMM_RX_WAITING", "COMM_RX_TIMEOUT", "COMM_RX_CORRUPT", "COMM_NOT_AVAILABLE", "ERRNUM_RESULT_FAIL",
    "ERRNUM_INSTRUCTION", "ERRNUM_CRC", "ERRNUM_DATA_RANGE", "ERRNUM_DATA_LENGTH", "ERRNUM_DATA_LIMIT",
    "ERRNUM_ACCESS", "ERRBIT_ALERT", "PortHandler", "PacketHandler",
)

#: baud rates the SDK's PortHandler.setBaudRate accepts (port_handler.getCFlagBaud)
SDK_BAUDRATES = (9600, 19200, 38400, 57600, 115200, 230400, 460800, 500000, 576000, 921600, 1000000, 1152000,
                 2000000, 2500000, 3000000, 3500000, 4000000)
#: the SDK's PortHandler opens at this rate before setBaudRate (port_handler.DEFAULT_BAUDRATE)
SDK_DEFAULT_BAUDRATE = 1000000
_LATENCY_TIMER_MS = 16  # port_handler.LATENCY_TIMER: the SDK's packet timeout counts it twice

_TX_RX_RESULT = {
    COMM_SUCCESS: "[TxRxResult] Communication success!",
    COMM_PORT_BUSY: "[TxRxResult] Port is in use!",
    COMM_TX_FAIL: "[TxRxResult] Failed transmit instruction packet!",
    COMM_RX_FAIL: "[TxRxResult] Failed get status packet from device!",
    COMM_TX_ERROR: "[TxRxResult] Incorrect instruction packet!",
    COMM_RX_WAITING: "[TxRxResult] Now receiving status packet!",
    COMM_RX_TIMEOUT: "[TxRxResult] There is no status packet!",
    COMM_RX_CORRUPT: "[TxRxResult] Incorrect status packet!",
    COMM_NOT_AVAILABLE: "[TxRxResult] Protocol does not support this function!",
}
_RX_PACKET_ERROR = {
    ERRNUM_RESULT_FAIL: "[RxPacketError] Failed to process the instruction packet!",
    ERRNUM_INSTRUCTION: "[RxPacketError] Undefined instruction or incorrect instruction!",
    ERRNUM_CRC: "[RxPacketError] CRC doesn't match!",
    ERRNUM_DATA_RANGE: "[RxPacketError] The data value is out of range!",
    ERRNUM_DATA_LENGTH: "[RxPacketError] The data length does not match as expected!",
    ERRNUM_DATA_LIMIT: "[RxPacketError] The data value exceeds the limit value!",
    ERRNUM_ACCESS: "[RxPacketError] Writing or Reading is not available to target address!",
}

# ---------------------------------------------------------------------------------------------
# the X-series servo (ROBOTIS e-Manual, XL330-M288-T and XM430-W350 control tables)
# ---------------------------------------------------------------------------------------------

#: Hardware Error Status (70) bits
HW_INPUT_VOLTAGE = 0x01
HW_OVERHEATING = 0x04
HW_MOTOR_ENCODER = 0x08
HW_ELECTRICAL_SHOCK = 0x10
HW_OVERLOAD = 0x20

#: the models the stand-in plays: model number, the Current Limit's maximum (and factory value),
#: the factory Shutdown bits, the largest Baud Rate code
MODELS = {
    "XL330-M288": {"model_number": 1200, "max_current": 1750, "shutdown": 53, "max_baud": 6},  # 1 mA a unit
    "XM430-W350": {"model_number": 1020, "max_current": 1193, "shutdown": 52, "max_baud": 7},  # 2.69 mA a unit
}
#: Baud Rate (8) value -> bit/s
BAUD_CODES = {0: 9600, 1: 57600, 2: 115200, 3: 1000000, 4: 2000000, 5: 3000000, 6: 4000000, 7: 4500000}
_OPERATING_MODES = (0, 1, 3, 4, 5, 16)
_POSITION_RANGE = 1048575  # Goal Position in extended / current-based position mode: +-256 turns

# address: (name, size, signed, writable, lo, hi); None bounds are computed (goal current)
_ITEMS: dict[int, tuple[str, int, bool, bool, int | None, int | None]] = {
    0: ("Model Number", 2, False, False, 0, 65535),
    6: ("Firmware Version", 1, False, False, 0, 255),
    7: ("ID", 1, False, True, 0, 252),
    8: ("Baud Rate", 1, False, True, 0, 7),
    9: ("Return Delay Time", 1, False, True, 0, 254),
    10: ("Drive Mode", 1, False, True, 0, 13),
    11: ("Operating Mode", 1, False, True, 0, 16),
    20: ("Homing Offset", 4, True, True, -_POSITION_RANGE, _POSITION_RANGE),
    38: ("Current Limit", 2, False, True, 0, None),
    63: ("Shutdown", 1, False, True, 0, 63),
    64: ("Torque Enable", 1, False, True, 0, 1),
    65: ("LED", 1, False, True, 0, 1),
    70: ("Hardware Error Status", 1, False, False, 0, 255),
    102: ("Goal Current", 2, True, True, None, None),
    112: ("Profile Velocity", 4, False, True, 0, 32767),
    116: ("Goal Position", 4, True, True, -_POSITION_RANGE, _POSITION_RANGE),
    122: ("Moving", 1, False, False, 0, 1),
    126: ("Present Current", 2, True, False, -32768, 32767),
    132: ("Present Position", 4, True, False, -(2**31), 2**31 - 1),
}
#: a forceps' jaws pressed together, current units a tick past closed (200 units: 50 ticks)
JAW_STIFFNESS = 4.0
_EEPROM_END = 64  # addresses below are EEPROM: writable only with the torque off
_TABLE_SIZE = 256


class SerialException(OSError):
    """pyserial's `serial.SerialException` (an IOError): what opening or using a port raises."""


class SerialTimeoutException(SerialException):
    """pyserial's write timeout."""


class PortNotOpenError(SerialException):
    """pyserial's error for a port used while closed."""

    def __init__(self):
        super().__init__("Attempting to use a port that is not open")


def _open_error(port: str, code: int) -> SerialException:
    # pyserial's own words (serialposix.Serial.open)
    return SerialException(code, f"could not open port {port}: [Errno {code}] {_errno_text(code)}: '{port}'")


def _errno_text(code: int) -> str:
    return os.strerror(code)


class SimXServo:
    """A simulated X-series servo: its control table, moving toward Goal Position at `speed`
    (ticks/s) while the torque is on; in current-based position mode (5) its push on an object
    (`press_on`) is bounded by Goal Current. Faults: `not_answering`, `inject_hardware_error`.

    `writes` logs every accepted write as (address, value); `turn_by_hand` moves a servo whose
    torque is off (as a hand does, for calibration)."""

    def __init__(self, servo_id: int = 1, *, model: str = "XL330-M288", baudrate: int = 57600,
                 position: int = 2048, speed: float = 1600.0, clock: Callable[[], float] = time.monotonic):
        if model not in MODELS:
            raise ValueError(f"stand-in servo model {model!r}: one of {sorted(MODELS)}")
        codes = {v: k for k, v in BAUD_CODES.items() if k <= MODELS[model]["max_baud"]}
        if baudrate not in codes:
            raise ValueError(f"stand-in servo baud rate {baudrate}: one of {sorted(codes)}")
        self.model = model
        self.max_current = MODELS[model]["max_current"]
        self.speed = float(speed)
        self.clock = clock
        self.table = bytearray(_TABLE_SIZE)
        self._store(0, MODELS[model]["model_number"])
        self._store(6, 52)
        self._store(7, servo_id)
        self._store(8, codes[baudrate])
        self._store(9, 250)
        self._store(11, 3)  # factory setting: position control
        self._store(38, self.max_current)
        self._store(63, MODELS[model]["shutdown"])
        self._store(102, self.max_current)
        #: object between the jaws: (contact tick, direction +1/-1 into it, stiffness in current units a tick)
        self.obstacle: tuple[float, int, float] | None = None
        self.pos = float(position)
        self._store(116, int(position))
        self._update_outputs(self.pos)
        self.not_answering = False
        self.writes: list[tuple[int, int]] = []
        self.reboots = 0
        self._t = clock()

    # -- the control table -------------------------------------------------------------------
    @property
    def id(self) -> int:
        return self.table[7]

    @property
    def baudrate(self) -> int:
        return BAUD_CODES[self.table[8]]

    def value(self, address: int) -> int:
        """The item at `address` as the servo holds it now (signed where the item is)."""
        self._advance()
        return self._load(address)

    def _load(self, address: int) -> int:
        _, size, signed, _, _, _ = _ITEMS[address]
        return int.from_bytes(self.table[address:address + size], "little", signed=signed)

    def _store(self, address: int, value: int) -> None:
        _, size, _, _, _, _ = _ITEMS[address]
        self.table[address:address + size] = (int(value) & ((1 << (8 * size)) - 1)).to_bytes(size, "little")

    @property
    def torque_on(self) -> bool:
        return self.table[64] == 1

    @property
    def hardware_error(self) -> int:
        return self.table[70]

    # -- faults and the world ----------------------------------------------------------------
    def inject_hardware_error(self, bits: int = HW_OVERLOAD) -> None:
        """Set Hardware Error Status bits: every status packet then carries the alert bit, and a
        bit that Shutdown (63) names switches the torque off, as the real servo does."""
        self._advance()
        self.table[70] |= bits
        if bits & self.table[63]:
            self.table[64] = 0

    def reboot(self) -> None:
        """The Reboot instruction (or a power cycle): errors cleared, torque off, RAM reset, and
        Present Position back within one turn (0..4095)."""
        self._advance()
        self.table[70] = 0
        self.table[64] = 0
        self.pos %= 4096
        self._update_outputs(self.pos)
        self._store(102, self._load(38))
        self._store(116, round(self.pos))
        self.reboots += 1
        self._t = self.clock()

    def press_on(self, contact: float, direction: int, stiffness: float) -> None:
        """An object (or the other jaw) at `contact` ticks: moving past it in `direction` (+1 or -1)
        compresses it like a spring of `stiffness` (current units a tick)."""
        if direction not in (1, -1) or not stiffness > 0:
            raise ValueError("direction is +1 or -1, stiffness > 0")
        self.obstacle = (float(contact), int(direction), float(stiffness))

    def turn_by_hand(self, position: int) -> None:
        """Move the horn by hand: the servo follows only while its torque is off."""
        self._advance()
        if not self.torque_on:
            self.pos = float(position)
            self._update_outputs(self.pos)

    # -- motion ------------------------------------------------------------------------------
    def _advance(self) -> None:
        now = self.clock()
        dt = max(0.0, now - self._t)
        self._t = now
        target = self.pos
        if self.torque_on and not self.table[70] and self.table[11] in (3, 4, 5):
            target = float(self._load(116))
            bound = abs(self._load(102)) if self.table[11] == 5 else self.max_current
            if self.obstacle is not None:
                contact, d, k = self.obstacle
                if (target - contact) * d > bound / k:
                    target = contact + d * bound / k
            step = self.speed * dt
            self.pos = target if abs(target - self.pos) <= step else self.pos + math.copysign(step, target - self.pos)
        self._update_outputs(target)

    def _update_outputs(self, target: float) -> None:
        current = 0.0
        if self.obstacle is not None:
            contact, d, k = self.obstacle
            depth = (self.pos - contact) * d
            if depth > 0.0:
                current = d * k * depth
        self._store(132, round(self.pos))
        self._store(126, round(current))
        self._store(122, int(abs(target - self.pos) > 0.5))

    # -- packets -----------------------------------------------------------------------------
    def _status(self, error: int) -> int:
        return error | (ERRBIT_ALERT if self.table[70] else 0)

    def read(self, address: int, length: int) -> tuple[list[int], int]:
        """A Read instruction: (data bytes, status error byte)."""
        self._advance()
        if address < 0 or length < 1 or address + length > _TABLE_SIZE:
            return [], self._status(ERRNUM_ACCESS)
        return list(self.table[address:address + length]), self._status(0)

    def write(self, address: int, data: list[int]) -> int:
        """A Write instruction: the status error byte (0: written)."""
        self._advance()
        item = _ITEMS.get(address)
        if item is None:
            return self._status(ERRNUM_ACCESS)
        _, size, signed, writable, lo, hi = item
        if len(data) != size:
            return self._status(ERRNUM_DATA_LENGTH)
        if not writable or (address < _EEPROM_END and self.torque_on):
            return self._status(ERRNUM_ACCESS)
        value = int.from_bytes(bytes(b & 0xFF for b in data), "little", signed=signed)
        if address == 8:
            hi = MODELS[self.model]["max_baud"]
        elif address == 38:
            hi = self.max_current
        elif address == 102:
            lo, hi = -self._load(38), self._load(38)
        assert lo is not None and hi is not None, f"the control table gives no range for address {address}"
        if not lo <= value <= hi or (address == 11 and value not in _OPERATING_MODES):
            return self._status(ERRNUM_DATA_RANGE)
        if address == 64 and value == 1 and self.table[70]:
            return self._status(ERRNUM_RESULT_FAIL)  # no torque until a reboot clears the error
        if address == 64 and value == 1 and not self.torque_on:
            self._t = self.clock()
        self._store(address, value)
        self.writes.append((address, value))
        return self._status(0)


class SimDevice:
    """A simulated serial device (a U2D2 or USB2Dynamixel) with servos on its bus.
    Faults: `open_error` (an errno: ENOENT no such device, EACCES no permission, EBUSY in use) and
    `unplugged` (every packet raises SerialException, as pyserial does for a pulled cable)."""

    def __init__(self, name: str, open_error: int | None = None):
        self.name = name
        self.open_error = open_error
        self.unplugged = False
        self.servos: dict[int, SimXServo] = {}
        self.packets = 0
        #: how long the real SDK would have waited for the status packets that did not come (s)
        self.waited_s = 0.0


def crc16(data: bytes | list[int]) -> int:
    """Protocol 2.0's CRC-16 (polynomial 0x8005, initial 0, not reflected): the SDK's updateCRC."""
    crc = 0
    for b in data:
        crc ^= (b & 0xFF) << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x8005) & 0xFFFF if crc & 0x8000 else (crc << 1) & 0xFFFF
    return crc


def _stuff(payload: bytes) -> bytes:
    # after the header, FF FF FD in a packet's body is sent as FF FF FD FD
    out = bytearray()
    for b in payload:
        out.append(b)
        if b == 0xFD and out[-3:-1] == b"\xff\xff" and len(out) >= 3:
            out.append(0xFD)
    return bytes(out)


class DynamixelWire:
    """The bytes of Protocol 2.0 on a `SimDevice`: a board for `StandinSerialModule` that parses
    instruction packets (header, CRC, byte stuffing; PING, READ, WRITE, REBOOT) and answers status
    packets from the device's servos, so the real dynamixel_sdk can run on simulated servos
    (``dynamixel_sdk.port_handler.serial`` replaced by a `StandinSerialModule`). A packet with a
    bad CRC, to a missing servo, or at another baud rate gets no answer; a broadcast is not
    answered (no broadcast ping). A packet is taken by its length field: dynamixel_sdk 4.1.0 sends
    instruction data unstuffed (txPacket drops the longer list addStuffing makes), so FF FF FD FD
    is unstuffed when it comes and an unstuffed FF FF FD is taken as data."""

    def __init__(self, device: SimDevice):
        self.device = device
        self.output = bytearray()
        self.not_answering = False
        self._input = bytearray()

    @property
    def open_error(self) -> int | None:
        return self.device.open_error

    @property
    def unplugged(self) -> bool:
        return self.device.unplugged

    def reset(self) -> None:  # a USB adapter does not reset the servos when its port opens
        self.output.clear()

    def feed(self, data: bytes, baudrate: int) -> None:
        self._input += data
        while True:
            start = self._input.find(b"\xff\xff\xfd\x00")
            if start < 0 or len(self._input) < start + 7:
                return
            del self._input[:start]
            length = self._input[5] | self._input[6] << 8
            if len(self._input) < 7 + length:
                return
            packet = bytes(self._input[:7 + length])
            del self._input[:7 + length]
            if crc16(packet[:-2]) == (packet[-2] | packet[-1] << 8):
                self._handle(packet[4], packet[7], packet[8:-2].replace(b"\xff\xff\xfd\xfd", b"\xff\xff\xfd"),
                             baudrate)

    def _handle(self, dxl_id: int, instruction: int, params: bytes, baudrate: int) -> None:
        self.device.packets += 1
        servo = self.device.servos.get(dxl_id)
        if servo is None or servo.not_answering or servo.baudrate != baudrate or self.not_answering:
            return
        data: bytes = b""
        if instruction == 1:  # PING
            data, error = bytes(servo.table[0:2]) + bytes([servo.table[6]]), servo._status(0)
        elif instruction == 2 and len(params) == 4:  # READ
            values, error = servo.read(params[0] | params[1] << 8, params[2] | params[3] << 8)
            data = bytes(values)
        elif instruction == 3 and len(params) >= 3:  # WRITE
            error = servo.write(params[0] | params[1] << 8, list(params[2:]))
        elif instruction == 8:  # REBOOT
            servo.reboot()
            error = 0
        else:
            error = servo._status(ERRNUM_INSTRUCTION)
        body = _stuff(bytes([0x55, error]) + data)
        head = bytes([0xFF, 0xFF, 0xFD, 0x00, dxl_id]) + (len(body) + 2).to_bytes(2, "little")
        crc = crc16(head + body)
        self.output += head + body + crc.to_bytes(2, "little")


class StandinPortHandler:
    """dynamixel_sdk's PortHandler (port_handler.py): the same methods, attributes and return
    values, on a `SimDevice` of the stand-in module. `openPort` opens at the SDK's default 1 Mbps,
    then `setBaudRate` reopens at the rate asked; both return False for a rate the SDK does not
    take and raise SerialException for a device that cannot be opened, as the real one does."""

    _bus: StandinDynamixelSDK  # set on the class the stand-in module hands out

    def __init__(self, port_name):
        self.is_open = False
        self.baudrate = SDK_DEFAULT_BAUDRATE
        self.packet_start_time = 0.0
        self.packet_timeout = 0.0
        self.tx_time_per_byte = 0.0
        self.is_using = False
        self.port_name = port_name
        self.ser: Any = None  # the serial port once opened

    def openPort(self):
        return self.setBaudRate(self.baudrate)

    def closePort(self):
        self.ser.close()  # AttributeError on a port never opened, as in the real one
        self.is_open = False

    def clearPort(self):
        self._device()

    def setPortName(self, port_name):
        self.port_name = port_name

    def getPortName(self):
        return self.port_name

    def setBaudRate(self, baudrate):
        baud = self.getCFlagBaud(baudrate)
        if baud <= 0:
            return False
        self.baudrate = baudrate
        return self.setupPort(baud)

    def getBaudRate(self):
        return self.baudrate

    def setupPort(self, cflag_baud):
        if self.is_open:
            self.closePort()
        device = self._bus.devices.get(self.port_name)
        if device is None:
            raise _open_error(self.port_name, _errno.ENOENT)
        if device.open_error is not None:
            raise _open_error(self.port_name, device.open_error)
        self.ser = _SimLine(device)
        self.is_open = True
        self.tx_time_per_byte = (1000.0 / self.baudrate) * 10.0
        return True

    def getCFlagBaud(self, baudrate):
        return baudrate if baudrate in SDK_BAUDRATES else -1

    def _device(self) -> SimDevice:
        if self.ser is None:
            raise AttributeError("'NoneType' object has no attribute 'reset_input_buffer'")
        return self.ser.device


class _SimLine:
    """What PortHandler.ser is: the open device."""

    def __init__(self, device: SimDevice):
        self.device = device
        self.is_open = True

    def close(self) -> None:
        self.is_open = False


class StandinPacketHandler:
    """dynamixel_sdk's Protocol2PacketHandler (protocol2_packet_handler.py): the instructions the
    jaw driver needs (ping, reboot, reads and writes of 1, 2 and 4 bytes), their return tuples and
    the SDK's result and error texts. A packet to a servo that is missing, `not_answering` or at
    another baud rate times out (COMM_RX_TIMEOUT, value 0); one on an unplugged device raises
    SerialException (pyserial's write fails)."""

    def __init__(self, bus: StandinDynamixelSDK):
        self._bus = bus

    def getProtocolVersion(self):
        return 2.0

    def getTxRxResult(self, result):
        return _TX_RX_RESULT.get(result, "")

    def getRxPacketError(self, error):
        if error & ERRBIT_ALERT:
            return "[RxPacketError] Hardware error occurred. Check the error at Control Table (Hardware Error Status)!"
        rest = error & ~ERRBIT_ALERT
        if rest == 0:
            return ""
        return _RX_PACKET_ERROR.get(rest, "[RxPacketError] Unknown error code!")

    def _servo(self, port, dxl_id, tx_length: int, rx_length: int) -> SimXServo | None:
        device = port._device()
        device.packets += 1
        if device.unplugged:
            raise SerialException("write failed: [Errno 5] Input/output error")
        servo = device.servos.get(dxl_id)
        if servo is None or servo.not_answering or servo.baudrate != port.baudrate:
            device.waited_s += (port.tx_time_per_byte * (tx_length + rx_length) + 2.0 * _LATENCY_TIMER_MS + 2.0) / 1000
            return None
        return servo

    def ping(self, port, dxl_id):
        if dxl_id >= BROADCAST_ID:
            return 0, COMM_NOT_AVAILABLE, 0
        servo = self._servo(port, dxl_id, 10, 14)
        if servo is None:
            return 0, COMM_RX_TIMEOUT, 0
        return servo._load(0), COMM_SUCCESS, servo._status(0)

    def reboot(self, port, dxl_id):
        servo = self._servo(port, dxl_id, 10, 11)
        if servo is None:
            return COMM_RX_TIMEOUT, 0
        servo.reboot()
        return COMM_SUCCESS, 0

    def readTxRx(self, port, dxl_id, address, length):
        if dxl_id >= BROADCAST_ID:
            return [], COMM_NOT_AVAILABLE, 0
        servo = self._servo(port, dxl_id, 14, 11 + length)
        if servo is None:
            return [], COMM_RX_TIMEOUT, 0
        data, error = servo.read(address, length)
        return data, COMM_SUCCESS, error

    def read1ByteTxRx(self, port, dxl_id, address):
        data, result, error = self.readTxRx(port, dxl_id, address, 1)
        return (data[0] if result == COMM_SUCCESS and data else 0), result, error

    def read2ByteTxRx(self, port, dxl_id, address):
        data, result, error = self.readTxRx(port, dxl_id, address, 2)
        return (int.from_bytes(bytes(data), "little") if result == COMM_SUCCESS and data else 0), result, error

    def read4ByteTxRx(self, port, dxl_id, address):
        data, result, error = self.readTxRx(port, dxl_id, address, 4)
        return (int.from_bytes(bytes(data), "little") if result == COMM_SUCCESS and data else 0), result, error

    def writeTxRx(self, port, dxl_id, address, length, data):
        servo = self._servo(port, dxl_id, 12 + length, 11)
        if servo is None:
            return COMM_RX_TIMEOUT, 0
        return COMM_SUCCESS, servo.write(address, list(data[0:length]))

    def writeTxOnly(self, port, dxl_id, address, length, data):
        device = port._device()
        device.packets += 1
        if device.unplugged:
            raise SerialException("write failed: [Errno 5] Input/output error")
        servo = device.servos.get(dxl_id)
        if servo is not None and not servo.not_answering and servo.baudrate == port.baudrate:
            servo.write(address, list(data[0:length]))
        return COMM_SUCCESS

    def write1ByteTxRx(self, port, dxl_id, address, data):
        return self.writeTxRx(port, dxl_id, address, 1, _bytes(data, 1))

    def write2ByteTxRx(self, port, dxl_id, address, data):
        return self.writeTxRx(port, dxl_id, address, 2, _bytes(data, 2))

    def write4ByteTxRx(self, port, dxl_id, address, data):
        return self.writeTxRx(port, dxl_id, address, 4, _bytes(data, 4))

    def write1ByteTxOnly(self, port, dxl_id, address, data):
        return self.writeTxOnly(port, dxl_id, address, 1, _bytes(data, 1))

    def write2ByteTxOnly(self, port, dxl_id, address, data):
        return self.writeTxOnly(port, dxl_id, address, 2, _bytes(data, 2))

    def write4ByteTxOnly(self, port, dxl_id, address, data):
        return self.writeTxOnly(port, dxl_id, address, 4, _bytes(data, 4))


def _bytes(value: int, size: int) -> list[int]:
    # the SDK's DXL_LOBYTE / DXL_HIBYTE of the words: two's complement for a negative value
    return list((int(value) & ((1 << (8 * size)) - 1)).to_bytes(size, "little"))


class StandinDynamixelSDK:
    """Passes where the `dynamixel_sdk` module goes: ``sdk.PortHandler(device)``,
    ``sdk.PacketHandler(2.0)`` and the SDK's constants (`SDK_NAMES`), over simulated devices.

    Set up the bus with `add_servo` (which adds its device) or `add_device` (a device with a fault
    or no servo); `servo` finds one again for fault injection. `clock` (s) drives the servos'
    motion: pass a fake clock to step time in a test."""

    BROADCAST_ID = BROADCAST_ID
    MAX_ID = MAX_ID
    COMM_SUCCESS = COMM_SUCCESS
    COMM_PORT_BUSY = COMM_PORT_BUSY
    COMM_TX_FAIL = COMM_TX_FAIL
    COMM_RX_FAIL = COMM_RX_FAIL
    COMM_TX_ERROR = COMM_TX_ERROR
    COMM_RX_WAITING = COMM_RX_WAITING
    COMM_RX_TIMEOUT = COMM_RX_TIMEOUT
    COMM_RX_CORRUPT = COMM_RX_CORRUPT
    COMM_NOT_AVAILABLE = COMM_NOT_AVAILABLE
    ERRNUM_RESULT_FAIL = ERRNUM_RESULT_FAIL
    ERRNUM_INSTRUCTION = ERRNUM_INSTRUCTION
    ERRNUM_CRC = ERRNUM_CRC
    ERRNUM_DATA_RANGE = ERRNUM_DATA_RANGE
    ERRNUM_DATA_LENGTH = ERRNUM_DATA_LENGTH
    ERRNUM_DATA_LIMIT = ERRNUM_DATA_LIMIT
    ERRNUM_ACCESS = ERRNUM_ACCESS
    ERRBIT_ALERT = ERRBIT_ALERT

    def __init__(self, clock: Callable[[], float] = time.monotonic):
        self.clock = clock
        self.devices: dict[str, SimDevice] = {}
        #: a class, like the real module's: ``PortHandler(port_name)``
        self.PortHandler = type("PortHandler", (StandinPortHandler,), {"_bus": self})

    def PacketHandler(self, protocol_version):
        """The real one returns a Protocol1PacketHandler for 1.0, a Protocol2PacketHandler
        otherwise; the stand-in speaks Protocol 2.0 only."""
        if protocol_version == 1.0:
            raise NotImplementedError("the dynamixel_sdk stand-in speaks Protocol 2.0 only")
        return StandinPacketHandler(self)

    def add_device(self, name: str, open_error: int | None = None) -> SimDevice:
        device = self.devices.get(name)
        if device is None:
            device = self.devices[name] = SimDevice(name, open_error)
        else:
            device.open_error = open_error
        return device

    def add_servo(self, device: str, servo_id: int = 1, **kwargs) -> SimXServo:
        """A `SimXServo` (keyword arguments: model, baudrate, position, speed) on `device`."""
        dev = self.devices.get(device) or self.add_device(device)
        servo = SimXServo(servo_id, clock=self.clock, **kwargs)
        dev.servos[servo_id] = servo
        return servo

    def servo(self, device: str, servo_id: int = 1) -> SimXServo:
        return self.devices[device].servos[servo_id]

    def add_jaw_servo(self, device: str, servo_id: int = 1, *, closed_ticks: int, open_ticks: int,
                      baudrate: int = 57600, stiffness: float = JAW_STIFFNESS, position: int | None = None,
                      **kwargs) -> SimXServo:
        """A servo on a forceps whose jaws meet at `closed_ticks`, so a squeeze past it presses them
        together with `stiffness` (current units a tick); at rest at `position` (default: closed)."""
        servo = self.add_servo(device, servo_id, baudrate=baudrate,
                               position=closed_ticks if position is None else position, **kwargs)
        servo.press_on(closed_ticks, 1 if closed_ticks > open_ticks else -1, stiffness)
        return servo


# ---------------------------------------------------------------------------------------------
# pyserial and the Arduino sketch
# ---------------------------------------------------------------------------------------------

EIGHTBITS = 8
PARITY_NONE = "N"
STOPBITS_ONE = 1


class SimArduinoJaw:
    """The sketch of docs/jaw_servo.md on a simulated board: on opening the port the board resets
    (no pulse, the servo limp) and prints ``READY``; ``J <us>`` sets the pulse width if it is inside
    [min_us, max_us] and answers ``OK <us>`` (else ``ERR range``); ``Q`` answers ``OK <us>`` (0
    before the first J); anything else ``ERR unknown``. Lines end in CR LF (Serial.println).

    Faults: `not_answering` (reads nothing, answers nothing), `garbled` (answers noise),
    `open_error` (an errno for opening its port), `unplugged`. `received` logs the lines read."""

    def __init__(self, *, min_us: int = 500, max_us: int = 2500, baudrate: int = 115200):
        self.min_us, self.max_us, self.baudrate = int(min_us), int(max_us), int(baudrate)
        self.pulse = 0
        self.not_answering = False
        self.garbled = False
        self.open_error: int | None = None
        self.unplugged = False
        self.received: list[str] = []
        self.resets = 0
        self._line = bytearray()
        self.output = bytearray()

    def reset(self) -> None:
        """What opening the port does to an Uno or Nano (DTR resets it)."""
        self.resets += 1
        self.pulse = 0
        self._line.clear()
        self.output.clear()
        if not self.not_answering:
            self.output += b"READY\r\n"

    def feed(self, data: bytes, baudrate: int) -> None:
        if self.not_answering or baudrate != self.baudrate:
            return  # at another baud rate the sketch reads noise and finds no line
        for c in data:
            if c == 0x0A:
                self._answer(self._line.decode(errors="replace"))
                self._line.clear()
            elif c != 0x0D and len(self._line) < 23:
                self._line.append(c)

    def _answer(self, line: str) -> None:
        self.received.append(line)
        if self.garbled:
            self.output += b"\xfe\x13?\r\n"
            return
        if line.startswith("J "):
            try:
                us = int(line[2:])
            except ValueError:
                us = -1
            if not self.min_us <= us <= self.max_us:
                self.output += b"ERR range\r\n"
                return
            self.pulse = us
            self.output += f"OK {us}\r\n".encode()
        elif line == "Q":
            self.output += f"OK {self.pulse}\r\n".encode()
        else:
            self.output += b"ERR unknown\r\n"


class StandinSerial:
    """pyserial's `serial.Serial`: the same constructor (a port given opens at once), `open`,
    `close`, `write`, `read`, `readline`, `reset_input_buffer`, `flush`, `in_waiting`, `is_open`,
    `timeout`; on a `SimArduinoJaw` of the stand-in module. Reads wait `timeout` (s) with the
    module's `sleep` when no data is there, and return what there is (b'' for nothing), as pyserial
    does; an unknown or faulty port raises SerialException with pyserial's words."""

    _module: StandinSerialModule  # set on the class the stand-in module hands out

    def __init__(self, port=None, baudrate=9600, bytesize=EIGHTBITS, parity=PARITY_NONE, stopbits=STOPBITS_ONE,
                 timeout=None, xonxoff=False, rtscts=False, write_timeout=None, dsrdtr=False,
                 inter_byte_timeout=None, exclusive=None, **kwargs):
        self.is_open = False
        self.port = port
        self.baudrate = baudrate
        self.bytesize, self.parity, self.stopbits = bytesize, parity, stopbits
        self._timeout = timeout
        self.write_timeout = write_timeout
        self._board: Any = None
        if port is not None:
            self.open()

    @property
    def timeout(self):
        return self._timeout

    @timeout.setter
    def timeout(self, timeout):
        if timeout is not None and timeout < 0:
            raise ValueError(f"Not a valid timeout: {timeout!r}")
        self._timeout = timeout

    def open(self):
        if self.port is None:
            raise SerialException("Port must be configured before it can be used.")
        if self.is_open:
            raise SerialException("Port is already open.")
        board = self._module.boards.get(self.port)
        if board is None:
            raise _open_error(self.port, _errno.ENOENT)
        if board.open_error is not None:
            raise _open_error(self.port, board.open_error)
        self._board = board
        self.is_open = True
        board.reset()

    def close(self):
        self.is_open = False

    def _live(self):
        if not self.is_open or self._board is None:
            raise PortNotOpenError()
        return self._board

    def write(self, data):
        board = self._live()
        if board.unplugged:
            raise SerialException("write failed: [Errno 5] Input/output error")
        data = bytes(data)
        board.feed(data, self.baudrate)
        return len(data)

    def flush(self):
        self._live()

    def reset_input_buffer(self):
        self._live().output.clear()

    @property
    def in_waiting(self):
        return len(self._live().output)

    def read(self, size=1):
        board = self._live()
        if board.unplugged:
            raise SerialException("device reports readiness to read but returned no data "
                                  "(device disconnected or multiple access on port?)")
        if len(board.output) < size:
            self._wait()
        out = bytes(board.output[:size])
        del board.output[:size]
        return out

    def readline(self, size=-1, /):
        board = self._live()
        if board.unplugged:
            raise SerialException("device reports readiness to read but returned no data "
                                  "(device disconnected or multiple access on port?)")
        out = board.output
        end = out.find(b"\n")
        if end >= 0 and (size < 0 or end < size):
            n = end + 1
        elif 0 <= size <= len(out):
            n = size
        else:
            self._wait()
            n = len(out) if size < 0 else min(size, len(out))
        line = bytes(out[:n])
        del out[:n]
        return line

    def _wait(self) -> None:
        if self._timeout is None:
            raise RuntimeError("the serial stand-in would block for ever: open the port with a timeout")
        self._module.sleep(self._timeout)

    def __enter__(self):
        return self

    def __exit__(self, *args):
        self.close()


class StandinSerialModule:
    """Passes where the `serial` module (pyserial) goes: ``Serial``, ``SerialException``,
    ``SerialTimeoutException``, ``PortNotOpenError`` and the framing constants, with boards added
    by `add_board` (`board` finds one again). `sleep` is what a read that finds no data waits with
    (pass a no-op to make timeouts instant)."""

    SerialException = SerialException
    SerialTimeoutException = SerialTimeoutException
    PortNotOpenError = PortNotOpenError
    EIGHTBITS = EIGHTBITS
    PARITY_NONE = PARITY_NONE
    STOPBITS_ONE = STOPBITS_ONE

    def __init__(self, sleep: Callable[[float], None] = time.sleep):
        self.sleep = sleep
        self.boards: dict[str, Any] = {}  # SimArduinoJaw, or what `attach` put there
        #: a class, like the real module's: ``Serial(port, baudrate, timeout=...)``
        self.Serial = type("Serial", (StandinSerial,), {"_module": self})

    def add_board(self, port: str, **kwargs) -> SimArduinoJaw:
        """A `SimArduinoJaw` (keyword arguments: min_us, max_us, baudrate) on `port`."""
        board = self.boards[port] = SimArduinoJaw(**kwargs)
        return board

    def board(self, port: str) -> SimArduinoJaw:
        return self.boards[port]

    def attach(self, port: str, board):
        """Put another board on `port`: anything with `reset()`, `feed(data, baudrate)`, an `output`
        bytearray, `open_error` and `unplugged` (a `DynamixelWire`, say)."""
        self.boards[port] = board
        return board

    def add_jaw_board(self, port: str, *, closed_us: int, open_us: int, squeeze_us: int = 0,
                      baudrate: int = 115200) -> SimArduinoJaw:
        """A board whose sketch's MIN_US..MAX_US cover the calibration: from `squeeze_us` past
        `closed_us` to `open_us`, as docs/jaw_servo.md says to set them."""
        press = closed_us + (squeeze_us if closed_us > open_us else -squeeze_us)
        return self.add_board(port, min_us=min(press, open_us), max_us=max(press, open_us), baudrate=baudrate)
