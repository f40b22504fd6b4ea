"""Pioneer ARCOS/AROS host protocol codec ("SIP protocol"): framing, checksum, commands, SIPs.

A packet is ``FA FB COUNT PAYLOAD CHK_HI CHK_LO`` with COUNT = len(PAYLOAD) + 2 and PAYLOAD[0]
the command number or packet type. The checksum is ARIA's ``calcCheckSum``: the payload's bytes
summed as big-endian 16-bit pairs (mod 2^16), an odd last byte XORed in, sent high byte first;
every other multi-byte value is little-endian. Client arguments: 0x3B + uint16 (positive int),
0x1B + magnitude (negative int), 0x2B + length + bytes (string). Robot-to-host strings are
NUL-terminated. Facts from AriaCoda, AMRISim and p2os (``shared/protocols/robot-protocols.md``
section 2). Pure functions and a resynchronizing decoder; no I/O.
"""

from __future__ import annotations

import logging
import struct
from collections.abc import Mapping
from dataclasses import dataclass
from enum import IntEnum

log = logging.getLogger(__name__)

HEADER = b"\xfa\xfb"
MAX_PACKET = 200  # bytes, header to checksum (p2os; AMRISim warns above it)
ARG_INT, ARG_NINT, ARG_STR = 0x3B, 0x1B, 0x2B


class Cmd(IntEnum):
    """Client commands (ArCommands.h). 0/1/2 are SYNC0/1/2 during the handshake."""

    PULSE = 0
    OPEN = 1
    CLOSE = 2
    POLLING = 3
    ENABLE = 4
    SETA = 5
    SETV = 6
    SETO = 7
    MOVE = 8
    ROTATE = 9
    SETRV = 10
    VEL = 11
    HEAD = 12
    DHEAD = 13
    SAY = 15
    CONFIG = 18
    ENCODER = 19
    RVEL = 21
    SETRA = 23
    SONAR = 28
    STOP = 29
    DIGOUT = 30
    VEL2 = 32
    IOREQUEST = 40
    BUMPSTALL = 44
    HOSTBAUD = 50
    ESTOP = 55
    GYRO = 58
    BATTERYINFO = 62


SYNC0, SYNC1, SYNC2 = 0, 1, 2
#: robot-to-host packet types
SIP_STOPPED, SIP_MOVING, CONFIG_PACKET = 0x32, 0x33, 0x20
SIP_TYPES = (SIP_STOPPED, SIP_MOVING)
#: FLAGS bits of the standard SIP
FLAG_MOTORS_ENABLED, FLAG_SONAR_MASK, FLAG_ESTOP = 0x01, 0x1E, 0x20


def checksum(payload: bytes | bytearray) -> int:
    """ARIA's checksum over the payload (command/type byte onwards)."""
    c = 0
    n = len(payload)
    for i in range(0, n - 1, 2):
        c = (c + ((payload[i] << 8) | payload[i + 1])) & 0xFFFF
    if n % 2:
        c ^= payload[-1]
    return c


def frame(payload: bytes | bytearray) -> bytes:
    """Wrap a payload in header, count and checksum."""
    if not payload or len(payload) + 5 > MAX_PACKET:
        raise ValueError(f"ARCOS payload must be 1..{MAX_PACKET - 5} bytes, got {len(payload)}")
    return HEADER + bytes([len(payload) + 2]) + bytes(payload) + checksum(payload).to_bytes(2, "big")


def encode_arg(arg: int | str | bytes | None) -> bytes:
    """A client argument: none, a signed int (|value| <= 32767) or a string."""
    if arg is None:
        return b""
    if isinstance(arg, (str, bytes)):
        data = arg.encode("latin-1") if isinstance(arg, str) else arg
        if len(data) > 190:
            raise ValueError("ARCOS string argument longer than 190 bytes")
        return bytes([ARG_STR, len(data)]) + data
    value = int(arg)
    if not -0x7FFF <= value <= 0x7FFF:
        raise ValueError(f"ARCOS int argument {value} out of range -32767..32767")
    if value >= 0:
        return bytes([ARG_INT]) + value.to_bytes(2, "little")
    return bytes([ARG_NINT]) + (-value).to_bytes(2, "little")


def command(cmd: int, arg: int | str | bytes | None = None) -> bytes:
    """A complete client command packet, e.g. ``command(Cmd.VEL, 200)``."""
    return frame(bytes([cmd]) + encode_arg(arg))


def encode_vel2(left_mm_s: float, right_mm_s: float, divisor: int = 20) -> bytes:
    """VEL2 (32): high byte = LEFT wheel, low byte = RIGHT, each a signed char x ``divisor`` mm/s
    (ArRobot::setVel2; the ArCommands.h comment has the sides swapped)."""
    left = max(-128, min(127, round(left_mm_s / divisor)))
    right = max(-128, min(127, round(right_mm_s / divisor)))
    value = struct.unpack("<h", bytes([right & 0xFF, left & 0xFF]))[0]
    return command(Cmd.VEL2, value)


def decode_vel2(value: int, divisor: int = 20) -> tuple[float, float]:
    """(left, right) mm/s from a VEL2 argument (the robot rebuilds the two's-complement value)."""
    raw = value & 0xFFFF
    left = struct.unpack("b", bytes([raw >> 8]))[0]
    right = struct.unpack("b", bytes([raw & 0xFF]))[0]
    return float(left * divisor), float(right * divisor)


def parse_command(payload: bytes | bytearray) -> tuple[int, int | bytes | None]:
    """(command, argument) from a client packet's payload, tolerant of what clients really send:
    no argument, an argument type byte with no value (p2os SETO: value 0), a short value."""
    cmd = payload[0]
    if len(payload) < 2:
        return cmd, None
    kind, rest = payload[1], bytes(payload[2:])
    if kind == ARG_STR:
        n = rest[0] if rest else 0
        return cmd, rest[1:1 + n]
    if kind in (ARG_INT, ARG_NINT):
        magnitude = int.from_bytes(rest[:2], "little") if rest else 0
        return cmd, -magnitude if kind == ARG_NINT else magnitude
    log.debug("ARCOS command %d with unknown argument type 0x%02X", cmd, kind)
    return cmd, None


class PacketDecoder:
    """Bytes -> payloads. Hunts for FA FB, so garbage between packets (e.g. ARIA's radio-modem
    wake string ``WMS2\\r``) is skipped; a bad count or checksum drops the header and resumes the
    hunt one byte later, counting one corrupt packet."""

    def __init__(self) -> None:
        self._buf = bytearray()
        self.corrupt_packets = 0
        self.total_packets = 0

    def feed(self, data: bytes) -> list[bytes]:
        self._buf += data
        out: list[bytes] = []
        buf = self._buf
        while True:
            start = buf.find(HEADER)
            if start < 0:
                del buf[:max(0, len(buf) - 1)]  # keep a trailing 0xFA that may start a header
                break
            if start:
                del buf[:start]
            if len(buf) < 3:
                break
            count = buf[2]
            if count < 3 or count + 3 > MAX_PACKET:
                self._reject()
                continue
            if len(buf) < count + 3:
                break
            payload = bytes(buf[3:3 + count - 2])
            chk = int.from_bytes(buf[1 + count:3 + count], "big")
            if chk != checksum(payload):
                self._reject()
                continue
            del buf[:count + 3]
            self.total_packets += 1
            out.append(payload)
        return out

    def _reject(self) -> None:
        self.corrupt_packets += 1
        del self._buf[0]


# SYNC2 and strings -------------------------------------------------------------------------------

def encode_sync2(name: str, robot_class: str, subclass: str) -> bytes:
    """The robot's SYNC2 reply: type 2 and three NUL-terminated strings."""
    return frame(bytes([SYNC2]) + b"".join(s.encode("latin-1") + b"\0" for s in (name, robot_class, subclass)))


def _strings(data: bytes, count: int) -> tuple[list[str], int]:
    out: list[str] = []
    pos = 0
    for _ in range(count):
        end = data.find(b"\0", pos)
        if end < 0:
            end = len(data)
        out.append(data[pos:end].decode("latin-1"))
        pos = min(len(data), end + 1)
    return out, pos


def decode_sync2(payload: bytes) -> tuple[str, str, str]:
    """(name, class, subclass) from a SYNC2 reply payload."""
    if not payload or payload[0] != SYNC2:
        raise ValueError("not a SYNC2 reply")
    (name, robot_class, subclass), _ = _strings(payload[1:], 3)
    return name, robot_class, subclass


# standard SIP --------------------------------------------------------------------------------------

@dataclass(frozen=True)
class Sip:
    """A standard server information packet, raw robot units (convert with :class:`UnitFactors`)."""

    moving: bool = False
    x: int = 0  # 15 bits used
    y: int = 0
    th: int = 0  # 2*pi/4096 rad units
    left_vel: int = 0  # mm/s / VelConvFactor
    right_vel: int = 0
    battery_dv: int = 0
    stall_bumpers: int = 0  # low byte: bit0 left stall, bits1-7 rear; high: bit0 right stall, bits1-7 front
    control: int = 0
    flags: int = 0
    compass: int = 0
    sonars: tuple[tuple[int, int], ...] = ()  # (sonar number, range in RangeConvFactor units)
    battery_x10: int | None = None  # decivolts; optional tail from here on
    charge_state: int | None = None
    rot_vel: int | None = None  # deg/s x 10
    fault_flags: int | None = None

    @property
    def left_stall(self) -> bool:
        return bool(self.stall_bumpers & 0x0001)

    @property
    def right_stall(self) -> bool:
        return bool(self.stall_bumpers & 0x0100)

    @property
    def front_bumpers(self) -> int:
        return (self.stall_bumpers >> 9) & 0x7F

    @property
    def rear_bumpers(self) -> int:
        return (self.stall_bumpers >> 1) & 0x7F

    @property
    def motors_enabled(self) -> bool:
        return bool(self.flags & FLAG_MOTORS_ENABLED)

    @property
    def estop(self) -> bool:
        return bool(self.flags & FLAG_ESTOP)


_SIP_HEAD = struct.Struct("<HHhhhBHhHBB")  # x y th lvel rvel battery stall control flags compass nsonar


def encode_sip(sip: Sip) -> bytes:
    """The SIP payload (type byte first) with ARIA's optional tail up to FAULTFLAGS."""
    out = bytearray([SIP_MOVING if sip.moving else SIP_STOPPED])
    out += _SIP_HEAD.pack(sip.x & 0x7FFF, sip.y & 0x7FFF, sip.th, sip.left_vel, sip.right_vel,
                          sip.battery_dv & 0xFF, sip.stall_bumpers & 0xFFFF, sip.control, sip.flags & 0xFFFF,
                          sip.compass & 0xFF, len(sip.sonars))
    for number, rng in sip.sonars:
        out += struct.pack("<BH", number, rng & 0xFFFF)
    out += bytes(5)  # GRIP_STATE, ANPORT, ANALOG, DIGIN, DIGOUT
    out += struct.pack("<HBhH", sip.battery_x10 or 0, sip.charge_state or 0, sip.rot_vel or 0, sip.fault_flags or 0)
    return bytes(out)


def decode_sip(payload: bytes) -> Sip:
    """A standard SIP from its payload (type 0x32/0x33); ValueError if it is not one."""
    if not payload or payload[0] not in SIP_TYPES:
        raise ValueError("not a standard SIP")
    if len(payload) < 1 + _SIP_HEAD.size:
        raise ValueError(f"SIP too short: {len(payload)} bytes")
    x, y, th, lv, rv, batt, stall, control, flags, compass, n = _SIP_HEAD.unpack_from(payload, 1)
    pos = 1 + _SIP_HEAD.size
    sonars = []
    for _ in range(n):
        if pos + 3 > len(payload):
            raise ValueError("SIP sonar list truncated")
        number, rng = struct.unpack_from("<BH", payload, pos)
        sonars.append((number, rng))
        pos += 3
    pos += 5  # GRIP_STATE, ANPORT, ANALOG, DIGIN, DIGOUT

    def tail(fmt: str) -> int | None:
        nonlocal pos
        size = struct.calcsize(fmt)
        if pos + size > len(payload):
            return None
        (value,) = struct.unpack_from(fmt, payload, pos)
        pos += size
        return int(value)

    battery_x10, charge, rot_vel, faults = tail("<H"), tail("<B"), tail("<h"), tail("<H")
    return Sip(moving=payload[0] == SIP_MOVING, x=x & 0x7FFF, y=y & 0x7FFF, th=th, left_vel=lv, right_vel=rv,
               battery_dv=batt, stall_bumpers=stall, control=control, flags=flags, compass=compass,
               sonars=tuple(sonars), battery_x10=battery_x10, charge_state=charge, rot_vel=rot_vel,
               fault_flags=faults)


def unwrap15(previous: int, current: int) -> int:
    """Signed change between two 15-bit wrapping position readings."""
    return ((current - previous + 0x4000) & 0x7FFF) - 0x4000


# CONFIG packet ------------------------------------------------------------------------------------

#: field name and kind, in order (ArRobotConfigPacketReader); "str" is NUL-terminated
CONFIG_FIELDS: tuple[tuple[str, str], ...] = (
    ("type", "str"), ("subtype", "str"), ("serial", "str"), ("four_mots", "u1"),
    ("rot_vel_top", "u2"), ("trans_vel_top", "u2"), ("rot_acc_top", "u2"), ("trans_acc_top", "u2"),
    ("pwm_max", "u2"), ("name", "str"), ("sip_cycle_ms", "u1"), ("host_baud", "u1"), ("aux1_baud", "u1"),
    ("gripper", "u2"), ("front_sonar", "u2"), ("rear_sonar", "u1"), ("low_battery_dv", "u2"),
    ("rev_count", "u2"), ("watchdog_ms", "u2"), ("normal_mpacs", "u1"), ("stall_val", "u2"),
    ("stall_count", "u2"), ("joy_vel", "u2"), ("joy_rvel", "u2"), ("rot_vel_max", "u2"),
    ("trans_vel_max", "u2"), ("rot_accel", "u2"), ("rot_decel", "u2"), ("rot_kp", "u2"), ("rot_kv", "u2"),
    ("rot_ki", "u2"), ("trans_accel", "u2"), ("trans_decel", "u2"), ("trans_kp", "u2"), ("trans_kv", "u2"),
    ("trans_ki", "u2"), ("front_bumps", "u1"), ("rear_bumps", "u1"), ("charger", "u1"),
    ("sonar_cycle", "u1"), ("autobaud", "u1"), ("gyro_type", "u1"), ("drift", "s2"), ("aux2_baud", "u1"),
    ("aux3_baud", "u1"), ("ticks_mm", "u2"), ("shutdown_v", "u2"), ("firmware_version", "str"),
)
_CONFIG_FMT = {"u1": "<B", "u2": "<H", "s2": "<h"}


def encode_config(values: Mapping[str, int | str]) -> bytes:
    """The CONFIG (0x20) payload; missing fields are 0 or empty."""
    out = bytearray([CONFIG_PACKET])
    for name, kind in CONFIG_FIELDS:
        value = values.get(name, "" if kind == "str" else 0)
        if kind == "str":
            out += str(value).encode("latin-1") + b"\0"
        else:
            out += struct.pack(_CONFIG_FMT[kind], int(value))
    return bytes(out)


def decode_config(payload: bytes) -> dict[str, int | str]:
    """Fields of a CONFIG (0x20) payload; a short packet's missing fields are left out."""
    if not payload or payload[0] != CONFIG_PACKET:
        raise ValueError("not a CONFIG packet")
    data = payload[1:]
    pos = 0
    out: dict[str, int | str] = {}
    for name, kind in CONFIG_FIELDS:
        if pos >= len(data):
            break
        if kind == "str":
            (text,), used = _strings(data[pos:], 1)
            out[name] = text
            pos += used
        else:
            fmt = _CONFIG_FMT[kind]
            if pos + struct.calcsize(fmt) > len(data):
                break
            out[name] = struct.unpack_from(fmt, data, pos)[0]
            pos += struct.calcsize(fmt)
    return out


# units -----------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class UnitFactors:
    """ARIA's per-robot conversion factors (params/*.p)."""

    dist_mm: float = 1.0  # DistConvFactor: mm per position unit
    angle_rad: float = 0.001534  # AngleConvFactor: rad per angle unit (2*pi/4096)
    vel_mm_s: float = 1.0  # VelConvFactor
    range_mm: float = 1.0  # RangeConvFactor
    diff_conv: float = 0.0034  # DiffConvFactor: rot vel (rad/s) = (right - left) / 2 * this
    vel2_divisor: int = 20


#: the SYNC2 subclass (lower-cased) selects the factors: old AROS "p3at" counts 0.465 mm units
UNIT_FACTORS = {
    "p3at": UnitFactors(dist_mm=0.465),
    "p3at-sh": UnitFactors(dist_mm=1.0),
}


def factors_for_subclass(subclass: str) -> UnitFactors:
    """Unit factors for a SYNC2 subclass; an unknown subclass gets the SH/ARCOS factors (mm units)."""
    key = subclass.strip().lower()
    if key not in UNIT_FACTORS:
        log.warning("unknown ARCOS robot subclass %r: using p3at-sh unit factors (1 mm per unit)", subclass)
    return UNIT_FACTORS.get(key, UNIT_FACTORS["p3at-sh"])
