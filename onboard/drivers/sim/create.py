"""A simulated iRobot Create 1 or Create 2 that speaks the Open Interface byte for byte.

Modes Off -> (Start) Passive -> (Safe/Full); in Off only Start (and Reset on a Create 2) is heard.
Opcodes are parsed with each model's data lengths; unknown opcodes are skipped one byte at a time
(real clients send them: pycreate2 sends songs, LEDs, digit LEDs, Stop). Drive and Drive Direct
act in Safe/Full only. Sensors (142) and Query List (149) answer at once; Stream (148) frames go
out every 15 ms of simulated time. In Safe mode a wheel drop, or a cliff while driving forward or
turning, stops the wheels and drops to Passive. Odometry sensors follow the model: Create 2
encoders (43/44, 508.8 ticks per 72-mm wheel turn, mod 65536); Create 1 distance (19) and angle
(20) reset at each read, and the angle reports whole degrees with the remainder lost at the read
(the "Create_Odometry_Bug": slow turns read 0). A Create 2 runs ``firmware`` (default 3.3.0, the
version its Reset banner names): up to 3.4.0 its angle packet counts degrees x 0.324056 (a client
divides by that; fixed in 3.4.1). Requested velocity and radius (39/40) report the last Drive,
requested wheel velocities (41/42) the last Drive Direct.
"""

from __future__ import annotations

import math
import struct
from collections import Counter

from onboard.drivers.base import Pose2D
from onboard.drivers.create_oi import (
    BAUD_CODES,
    BUMP_LEFT,
    BUMP_RIGHT,
    MAIN_BRUSH_OVERCURRENT,
    MAX_WHEEL_MM_S,
    MODELS,
    RADIUS_STRAIGHT,
    RADIUS_STRAIGHT_ALT,
    UPDATE_PERIOD_S,
    WHEEL_DROP_CASTER,
    WHEEL_DROP_LEFT,
    WHEEL_DROP_RIGHT,
    WHEEL_OVERCURRENT_LEFT,
    WHEEL_OVERCURRENT_RIGHT,
    Op,
    command_data_length,
    encode_packets,
    encode_stream_frame,
    wheel_speeds_from_drive,
)
from onboard.drivers.sim.device import SimRobot

OFF, PASSIVE, SAFE, FULL = 0, 1, 2, 3
#: Create 2 firmware up to this version reports angle (20) x ANGLE_SCALE_OLD_FIRMWARE (protocol notes 1.3)
LAST_SCALED_ANGLE_FIRMWARE = (3, 4, 0)
ANGLE_SCALE_OLD_FIRMWARE = 0.324056
#: distance and angle are wrong before 3.3.0 (protocol notes 1.3): not simulated
FIRST_SIMULATED_FIRMWARE = (3, 3, 0)


def reset_banner(firmware: tuple[int, int, int]) -> bytes:
    """What a Create 2 prints after Reset (7): its boot lines, ending with the firmware release."""
    release = ".".join(str(v) for v in firmware)
    return f"bl-start\r\nSTR730\r\nonboard simulated Create 2\r\nr3_robot/tags/release-{release}\r\n".encode()


class SimCreate(SimRobot):
    """Create 1 (``model="create1"``) or Create 2 (``model="create2"``) over the OI."""

    period_s = UPDATE_PERIOD_S

    def __init__(self, model: str = "create2", *, start_pose: Pose2D | None = None, seed: int = 0,
                 slip_std: float = 0.0, stream_supported: bool = True,
                 firmware: tuple[int, int, int] = FIRST_SIMULATED_FIRMWARE) -> None:
        super().__init__(start_pose=start_pose, seed=seed, slip_std=slip_std)
        if model not in MODELS:
            raise ValueError(f"unknown Create model {model!r} (create1 or create2)")
        if firmware < FIRST_SIMULATED_FIRMWARE:
            raise ValueError(f"Create 2 firmware {firmware} is not simulated: before 3.3.0 distance and angle "
                             "are wrong in ways the notes do not describe")
        self.model = MODELS[model]
        self.firmware = firmware
        #: the factor packet 20 applies to the degrees turned (Create 2 up to 3.4.0: 0.324056)
        self.angle_scale = ANGLE_SCALE_OLD_FIRMWARE if (
            self.model.has_encoders and firmware <= LAST_SCALED_ANGLE_FIRMWARE) else 1.0
        self.stream_supported = stream_supported
        self.mode = OFF
        self.baud = self.model.default_baud
        self.stream_ids: tuple[int, ...] = ()
        self.streaming = False
        self.right_mm_s = 0.0
        self.left_mm_s = 0.0
        #: what packets 39/40 (last Drive) and 41/42 (last Drive Direct) report
        self.requested_velocity = 0
        self.requested_radius = 0
        self.requested_right = 0
        self.requested_left = 0
        self.bumps = 0  # bits of packet 7
        self.overcurrents = 0  # bits of packet 14
        self.cliffs = [False, False, False, False]  # left, front left, front right, right
        self.voltage_mv = 16000 if self.model.has_encoders else 15500
        #: opcodes received (by number), and bytes skipped as unknown opcodes
        self.opcode_counts: Counter[int] = Counter()
        self.unknown_bytes = 0
        self._buf = bytearray()
        self._encoders = [0.0, 0.0]  # left, right, ticks
        self._distance_mm = 0.0
        self._angle_deg = 0.0
        self._wake = {Op.START, Op.RESET} if self.model.has_encoders else {Op.START}

    @property
    def wheel_speeds(self) -> tuple[float, float]:
        return self.left_mm_s / 1000.0, self.right_mm_s / 1000.0

    # injection -----------------------------------------------------------------------------------

    def set_bump(self, left: bool = False, right: bool = False) -> None:
        """Press or release the bumper halves (held until changed)."""
        with self._cond:
            self.bumps = (self.bumps & ~(BUMP_LEFT | BUMP_RIGHT)) | (BUMP_LEFT if left else 0) | (
                BUMP_RIGHT if right else 0)

    def set_wheel_drop(self, left: bool = False, right: bool = False, caster: bool = False) -> None:
        """Lift wheels off the floor (the caster switch exists on Create 1 only)."""
        with self._cond:
            bits = (WHEEL_DROP_LEFT if left else 0) | (WHEEL_DROP_RIGHT if right else 0)
            if caster and not self.model.has_encoders:
                bits |= WHEEL_DROP_CASTER
            self.bumps = (self.bumps & (BUMP_LEFT | BUMP_RIGHT)) | bits
            self._safe_mode_check()

    def set_overcurrent(self, left_wheel: bool = False, right_wheel: bool = False, main_brush: bool = False) -> None:
        """Overcurrent bits of packet 14 (held until changed): a wheel's motor working against a load."""
        with self._cond:
            self.overcurrents = ((WHEEL_OVERCURRENT_LEFT if left_wheel else 0)
                                 | (WHEEL_OVERCURRENT_RIGHT if right_wheel else 0)
                                 | (MAIN_BRUSH_OVERCURRENT if main_brush else 0))

    def set_wheel_stall(self, left: bool = False, right: bool = False) -> None:
        """The wheel overcurrent bits of packet 14 (the main brush's bit is kept)."""
        self.set_overcurrent(left, right, main_brush=bool(self.overcurrents & MAIN_BRUSH_OVERCURRENT))

    def set_cliffs(self, left: bool = False, front_left: bool = False, front_right: bool = False,
                   right: bool = False) -> None:
        """Cliff sensors that see a drop (held until changed)."""
        with self._cond:
            self.cliffs = [left, front_left, front_right, right]
            self._safe_mode_check()

    # protocol --------------------------------------------------------------------------------------

    def _feed(self, data: bytes) -> None:
        buf = self._buf
        buf += data
        while buf:
            op = buf[0]
            if self.mode == OFF and op not in self._wake:
                del buf[0]
                continue
            if op not in self.model.opcodes:
                self.unknown_bytes += 1
                del buf[0]
                continue
            n = command_data_length(self.model, op, buf[1:])
            if n is None or len(buf) < 1 + n:
                return
            args = bytes(buf[1:1 + n])
            del buf[:1 + n]
            self.opcode_counts[op] += 1
            self._execute(op, args)

    def _execute(self, op: int, args: bytes) -> None:
        if op == Op.START:
            self.mode = PASSIVE
            self._halt()
        elif op in (Op.CONTROL, Op.SAFE):
            self.mode = SAFE
            self._safe_mode_check()
        elif op == Op.FULL:
            self.mode = FULL
        elif op in (Op.POWER, Op.SPOT, Op.CLEAN, Op.MAX_OR_DEMO, Op.SEEK_DOCK):
            self.mode = PASSIVE  # the cleaning / demo behaviours themselves are not simulated
            self._halt()
        elif op in (Op.RESET, Op.STOP):
            self.mode, self.streaming = OFF, False
            self._halt()
            if op == Op.RESET:
                self._emit(reset_banner(self.firmware))
        elif op == Op.BAUD:
            if args[0] < len(BAUD_CODES):
                self.baud = BAUD_CODES[args[0]]
        elif op in (Op.DRIVE, Op.DRIVE_DIRECT, Op.DRIVE_PWM):
            self._drive(op, args)
        elif op == Op.SENSORS:
            self._reply((args[0],))
        elif op == Op.QUERY_LIST:
            self._reply(tuple(args[1:]))
        elif op == Op.STREAM:
            if self.stream_supported:
                self.stream_ids = tuple(i for i in args[1:] if self._known(i))
                self.streaming = bool(self.stream_ids)
        elif op == Op.PAUSE_RESUME_STREAM:
            self.streaming = bool(args[0]) and bool(self.stream_ids)
        # LEDs, songs, motors, digit LEDs, schedules, scripts: accepted, no effect on motion

    def _drive(self, op: int, args: bytes) -> None:
        if self.mode not in (SAFE, FULL):
            return
        if op == Op.DRIVE:
            velocity, raw_radius = struct.unpack(">hH", args)
            radius = raw_radius if raw_radius in (RADIUS_STRAIGHT, RADIUS_STRAIGHT_ALT) else struct.unpack(
                ">h", args[2:])[0]
            right, left = wheel_speeds_from_drive(velocity, radius, self.model.wheel_base_m * 1000.0)
            self.requested_velocity = velocity
            self.requested_radius = struct.unpack(">h", args[2:])[0]
        elif op == Op.DRIVE_DIRECT:
            right, left = (max(-MAX_WHEEL_MM_S, min(MAX_WHEEL_MM_S, w)) for w in struct.unpack(">hh", args))
            self.requested_right, self.requested_left = right, left
        else:  # PWM: full scale 255 taken as full speed
            r_pwm, l_pwm = struct.unpack(">hh", args)
            right, left = r_pwm / 255.0 * MAX_WHEEL_MM_S, l_pwm / 255.0 * MAX_WHEEL_MM_S
        self._set_wheels(right, left)
        self._safe_mode_check()

    def _set_wheels(self, right: float, left: float) -> None:
        lim = float(MAX_WHEEL_MM_S)
        self.right_mm_s = max(-lim, min(lim, float(right)))
        self.left_mm_s = max(-lim, min(lim, float(left)))

    def _halt(self) -> None:
        """The robot stops on its own (a mode change, a safety stop): no drive request stands."""
        self._set_wheels(0.0, 0.0)
        self.requested_velocity = self.requested_radius = self.requested_right = self.requested_left = 0

    def _safe_mode_check(self) -> None:
        """Safe mode: a wheel drop, or a cliff while going forward or turning, stops and -> Passive."""
        if self.mode != SAFE:
            return
        dropped = bool(self.bumps & self.model.wheel_drop_mask)
        moving = self.right_mm_s != 0 or self.left_mm_s != 0
        backing_straight = self.right_mm_s < 0 and self.left_mm_s < 0 and self.right_mm_s == self.left_mm_s
        if dropped or (any(self.cliffs) and moving and not backing_straight):
            self._halt()
            self.mode = PASSIVE

    def _known(self, packet_id: int) -> bool:
        return packet_id in self.model.packets or packet_id in self.model.groups

    def _reply(self, packet_ids: tuple[int, ...]) -> None:
        ids = tuple(i for i in packet_ids if self._known(i))
        if ids:
            self._emit(encode_packets(self.model, ids, self._read_values(ids)))

    def _read_values(self, packet_ids: tuple[int, ...]) -> dict[int, int]:
        """Current packet values; reading 19/20 resets them (the remainder of 20 is lost on a
        Create 1: the whole-degree angle bug)."""
        members = {m for pid in packet_ids for m in self.model.members(pid)}
        values = self._values()
        if 19 in members:
            d = max(-32768, min(32767, int(self._distance_mm)))
            self._distance_mm -= d
            values[19] = d
        if 20 in members:
            a = max(-32768, min(32767, int(self._angle_deg * self.angle_scale)))
            self._angle_deg = 0.0 if not self.model.has_encoders else self._angle_deg - a / self.angle_scale
            values[20] = a
        return values

    def _values(self) -> dict[int, int]:
        moving = self.right_mm_s != 0 or self.left_mm_s != 0
        cliff_signal = [100 if c else 2500 for c in self.cliffs]
        values = {
            7: self.bumps, 9: int(self.cliffs[0]), 10: int(self.cliffs[1]), 11: int(self.cliffs[2]),
            12: int(self.cliffs[3]), 14: self.overcurrents, 21: 0, 22: self.voltage_mv,
            23: -900 if moving else -200, 24: 25,
            25: 2400, 26: 2696, 28: cliff_signal[0], 29: cliff_signal[1], 30: cliff_signal[2], 31: cliff_signal[3],
            35: self.mode, 38: len(self.stream_ids), 39: self.requested_velocity, 40: self.requested_radius,
            41: self.requested_right, 42: self.requested_left,
        }
        if self.model.has_encoders:
            values[43] = _wrap16(self._encoders[0])
            values[44] = _wrap16(self._encoders[1])
        return values

    # time ------------------------------------------------------------------------------------------

    def _integrate(self, h: float) -> None:
        if h <= 0:
            return
        left, right = self.left_mm_s / 1000.0, self.right_mm_s / 1000.0
        wb = self.model.wheel_base_m
        self._move_truth((left + right) / 2.0, (right - left) / wb, h)
        dl, dr = left * h, right * h
        self._distance_mm += (dl + dr) / 2.0 * 1000.0
        self._angle_deg += math.degrees((dr - dl) / wb)
        if self.model.has_encoders:
            self._encoders[0] += dl * 1000.0 / self.model.mm_per_tick
            self._encoders[1] += dr * 1000.0 / self.model.mm_per_tick

    def _tick(self) -> None:
        self._safe_mode_check()
        if self.streaming and self.mode != OFF:
            self._emit(encode_stream_frame(self.model, self.stream_ids, self._read_values(self.stream_ids)))


def _wrap16(ticks: float) -> int:
    """Cumulative encoder count as the robot sends it: 16-bit two's complement, rolling over."""
    return ((math.floor(ticks) + 32768) % 65536) - 32768
