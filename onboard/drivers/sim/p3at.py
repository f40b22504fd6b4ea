"""A simulated Pioneer P3-AT that speaks ARCOS (the SIP protocol) byte for byte.

Handshake as AMRISim answers it: SYNC0 and SYNC1 are echoed, SYNC2 gets name, class and subclass
(out-of-sequence syncs are answered with the client's number), then OPEN starts a standard SIP
every ``sip_cycle_s`` (100 ms) of simulated time. A new client that sends SYNC0 to an open robot
hears SIPs (that SYNC0 is a PULSE), as a real one does; CLOSE stops them. Motors move only after
ENABLE 1. VEL/RVEL/ROTATE/VEL2 set targets reached at the SETA/SETRA acceleration; the watchdog
stops the robot after 2 s without any command (PULSE counts). Positions are sent in the units the
subclass implies (``p3at``: 0.465 mm; ``p3at-sh``: 1 mm), 15 bits, wrapping.

Sonar: with the arrays on (FLAGS bits 1-4, SONAR 1), every SIP carries all 16 readings, as
AMRISim sends them: the two rings of 8 discs at ARIA's ``params/p3at.p`` positions, each a beam
of rays into the world's walls (:attr:`~onboard.drivers.sim.device.SimRobot.ray_cast`, cast
from the robot's centre, less the disc's offset along each ray), the nearest echo winning. A
beam with no echo, and every beam of a robot in no world (``onboard sim device p3at``), reads
the maximum range, as AMRISim's Stage ranger reports its range bound.

CONFIG: on a serial link (a pty, simwire://) what a P3-AT sends: autobaud 2 (ARIA may then switch
to the parameter file's SwitchToBaudRate with HOSTBAUD) and a numeric serial number; over TCP
what AMRISim sends: serial "SIM" and no autobaud, so ARIA knows it talks to a simulator.
"""

from __future__ import annotations

import math
from collections import Counter

from onboard.drivers.arcos import (
    FLAG_ESTOP,
    FLAG_MOTORS_ENABLED,
    FLAG_SONAR_MASK,
    SYNC0,
    SYNC1,
    SYNC2,
    Cmd,
    PacketDecoder,
    Sip,
    decode_vel2,
    encode_config,
    encode_sip,
    encode_sync2,
    factors_for_subclass,
    frame,
    parse_command,
)
from onboard.drivers.base import Pose2D
from onboard.drivers.odometry import advance_pose
from onboard.drivers.sim.device import SimRobot

IDLE, SYNCING, SYNCED, OPEN = "idle", "syncing", "synced", "open"
MAX_VEL_MM_S, MAX_RVEL_DEG_S = 1200, 300  # params/p3at.p MaxVelocity / MaxRVelocity

#: the 16 sonar discs, sonar number = index: x, y (mm, robot frame, x forward, y left) and the
#: disc's heading (degrees, + = left); front ring 0-7, rear ring 8-15 (ARIA params/p3at.p SonarUnit)
SONAR_DISCS: tuple[tuple[int, int, int], ...] = (
    (147, 136, 90), (193, 119, 50), (227, 79, 30), (245, 27, 10),
    (245, -27, -10), (227, -79, -30), (193, -119, -50), (147, -136, -90),
    (-144, -136, -90), (-189, -119, -130), (-223, -79, -150), (-241, -27, -170),
    (-241, 27, 170), (-223, 79, 150), (-189, 119, 130), (-144, 136, 90),
)
#: what a sonar reads with no echo, mm (the simulated range bound)
SONAR_MAX_RANGE_MM = 5000
#: a beam is this many rays spread evenly over +- SONAR_HALF_BEAM_DEG around the disc's heading
SONAR_BEAM_RAYS, SONAR_HALF_BEAM_DEG = 5, 10.0
#: CONFIG autobaud byte: 2 = the robot can switch its host baud rate (protocol notes 2.5, 2.2 step 7)
AUTOBAUD_CAN_SWITCH = 2
#: HOSTBAUD codes (protocol notes 2.3): 0 = 9600 ... 4 = 115200
HOST_BAUDS = (9600, 19200, 38400, 57600, 115200)


class SimP3AT(SimRobot):
    """A P3-AT behind ARCOS; ``subclass`` is what SYNC2 answers and selects the position units."""

    def __init__(self, *, subclass: str = "p3at", name: str = "onboard-sim", start_pose: Pose2D | None = None,
                 seed: int = 0, slip_std: float = 0.0, sip_cycle_s: float = 0.1, watchdog_s: float = 2.0,
                 battery_v: float = 12.9, serial_number: str = "1000001") -> None:
        super().__init__(start_pose=start_pose, seed=seed, slip_std=slip_std)
        self.period_s = sip_cycle_s
        self.name, self.subclass = name, subclass
        self.factors = factors_for_subclass(subclass)
        self.watchdog_s = watchdog_s
        self.battery_v = battery_v
        self.state = IDLE
        self.motors_enabled = False
        self.estop = False
        self.sonar_on = True
        #: CONFIG serial number on a serial link (over TCP the robot says "SIM", as AMRISim does)
        self.serial_number = serial_number
        #: HOSTBAUD code in effect (0 = 9600, the ARCOS default)
        self.host_baud_code = 0
        self.front_bumpers = 0
        self.rear_bumpers = 0
        self.stall = (False, False)
        self.target_v = 0.0  # mm/s
        self.target_w = 0.0  # deg/s
        self.v = 0.0
        self.w = 0.0
        self.trans_accel = self.trans_decel = 300.0  # mm/s^2
        self.rot_accel = self.rot_decel = 100.0  # deg/s^2
        self.max_v, self.max_w = float(MAX_VEL_MM_S), float(MAX_RVEL_DEG_S)
        #: the robot's own dead reckoning (mm, mm, rad), reset by SETO
        self.odometry = Pose2D()
        #: commands received while open, by number (the handshake's SYNCs are not counted)
        self.command_counts: Counter[int] = Counter()
        self.watchdog_stops = 0
        self._last_command_t = 0.0
        self._decoder = PacketDecoder()

    @property
    def corrupt_packets(self) -> int:
        """Client packets dropped for a bad count or checksum."""
        return self._decoder.corrupt_packets

    @property
    def wheel_speeds(self) -> tuple[float, float]:
        half = math.radians(self.w) / self.factors.diff_conv  # mm/s: (right - left) / 2
        return (self.v - half) / 1000.0, (self.v + half) / 1000.0

    # injection -----------------------------------------------------------------------------------

    def set_bump(self, left: bool = False, right: bool = False) -> None:
        """Front bumper segments: leftmost (bit 1) and rightmost (bit 5) of the five."""
        with self._cond:
            self.front_bumpers = (0x01 if left else 0) | (0x10 if right else 0)

    def set_rear_bump(self, left: bool = False, right: bool = False) -> None:
        """Rear bumper segments, as seen from behind the robot: leftmost (bit 1) and rightmost (bit 5)."""
        with self._cond:
            self.rear_bumpers = (0x01 if left else 0) | (0x10 if right else 0)

    def set_wheel_stall(self, left: bool = False, right: bool = False) -> None:
        """The STALL bits of each side's motors (held until changed)."""
        with self._cond:
            self.stall = (left, right)

    def set_estop(self, pressed: bool) -> None:
        """The red button: motors off at once; they stay off until the host sends ENABLE again."""
        with self._cond:
            self.estop = pressed
            if pressed:
                self._motors_off()

    # protocol ------------------------------------------------------------------------------------

    def _feed(self, data: bytes) -> None:
        for payload in self._decoder.feed(data):
            cmd, arg = parse_command(payload)
            self._last_command_t = self.time
            if self.state == OPEN:
                self.command_counts[cmd] += 1
                self._command(cmd, arg)
            else:
                self._sync(cmd)

    def _sync(self, cmd: int) -> None:
        if cmd == SYNC0:
            self.state = SYNCING
            self._emit(frame(bytes([SYNC0])))
        elif cmd == SYNC1 and self.state == SYNCED:  # 1 after the handshake is OPEN
            self.state = OPEN
        elif cmd == SYNC1:
            self._emit(frame(bytes([SYNC1])))
        elif cmd == SYNC2:
            self.state = SYNCED
            self._emit(encode_sync2(self.name, "Pioneer", self.subclass))

    def _command(self, cmd: int, arg: int | bytes | None) -> None:
        value = arg if isinstance(arg, int) else 0
        if cmd == Cmd.CLOSE:
            self.state = IDLE
            self._motors_off()
        elif cmd == Cmd.ENABLE:
            if value and not self.estop:
                self.motors_enabled = True
            else:
                self._motors_off()
        elif cmd == Cmd.SETA:
            if value > 0:
                self.trans_accel = float(value)
            elif value < 0:
                self.trans_decel = float(-value)
        elif cmd == Cmd.SETRA:
            if value > 0:
                self.rot_accel = float(value)
            elif value < 0:
                self.rot_decel = float(-value)
        elif cmd == Cmd.SETV:
            self.max_v = float(min(abs(value), MAX_VEL_MM_S))
        elif cmd == Cmd.SETRV:
            self.max_w = float(min(abs(value), MAX_RVEL_DEG_S))
        elif cmd == Cmd.SETO:
            self.odometry = Pose2D()
        elif cmd == Cmd.VEL:
            self._set_targets(float(value), self.target_w)
        elif cmd in (Cmd.RVEL, Cmd.ROTATE):
            self._set_targets(self.target_v, float(value))
        elif cmd == Cmd.VEL2:
            left, right = decode_vel2(value, self.factors.vel2_divisor)
            self._set_targets((left + right) / 2.0, math.degrees((right - left) / 2.0 * self.factors.diff_conv))
        elif cmd == Cmd.STOP:
            self._set_targets(0.0, 0.0)
        elif cmd == Cmd.ESTOP:
            self.target_v = self.target_w = self.v = self.w = 0.0
        elif cmd == Cmd.CONFIG:
            self._emit(frame(self._config_payload()))
        elif cmd == Cmd.SONAR:
            self.sonar_on = bool(value)
        elif cmd == Cmd.HOSTBAUD and 0 <= value < len(HOST_BAUDS):
            self.host_baud_code = value  # a pty has no baud rate: the link carries on at any
        # PULSE, OPEN again, MOVE/HEAD (position modes), BUMPSTALL, BATTERYINFO, aux ports: no effect

    def _set_targets(self, v: float, w: float) -> None:
        if not self.motors_enabled:
            return
        self.target_v = max(-self.max_v, min(self.max_v, v))
        self.target_w = max(-self.max_w, min(self.max_w, w))

    def _motors_off(self) -> None:
        self.motors_enabled = False
        self.target_v = self.target_w = self.v = self.w = 0.0

    def _config_payload(self) -> bytes:
        serial = self.link == "serial"
        return encode_config({
            "type": "Pioneer", "subtype": self.subclass, "serial": self.serial_number if serial else "SIM",
            "four_mots": 1, "rot_vel_top": MAX_RVEL_DEG_S, "trans_vel_top": MAX_VEL_MM_S, "rot_acc_top": 300,
            "trans_acc_top": 1000, "pwm_max": 1000, "name": self.name, "sip_cycle_ms": round(self.period_s * 1000),
            "host_baud": self.host_baud_code, "front_sonar": 1, "rear_sonar": 1,
            "watchdog_ms": round(self.watchdog_s * 1000), "rot_vel_max": round(self.max_w),
            "trans_vel_max": round(self.max_v), "rot_accel": round(self.rot_accel), "rot_decel": round(self.rot_decel),
            "trans_accel": round(self.trans_accel), "trans_decel": round(self.trans_decel), "front_bumps": 5,
            "rear_bumps": 5, "autobaud": AUTOBAUD_CAN_SWITCH if serial else 0, "firmware_version": "onboard-sim",
        })

    def sonar_ranges_mm(self) -> list[int]:
        """What the 16 sonars read now (mm, by sonar number), from the true pose and the walls.

        All beams are cast in one call from the robot's centre; each ray's length less the disc's
        offset along it is the range from the disc (exact for a wall that ray meets beyond the disc).
        """
        if self.ray_cast is None:
            return [SONAR_MAX_RANGE_MM] * len(SONAR_DISCS)
        p = self.true_pose
        half = math.radians(SONAR_HALF_BEAM_DEG)
        spread = [half * (2 * k / (SONAR_BEAM_RAYS - 1) - 1) for k in range(SONAR_BEAM_RAYS)]
        rays = [(dx, dy, math.radians(heading) + a) for dx, dy, heading in SONAR_DISCS for a in spread]
        lengths = list(self.ray_cast(p.x, p.y, [p.theta + a for _, _, a in rays]))
        echoes = [length * 1000.0 - (dx * math.cos(a) + dy * math.sin(a))
                  for (dx, dy, a), length in zip(rays, lengths, strict=True)]
        return [round(min(float(SONAR_MAX_RANGE_MM), min(echoes[n * SONAR_BEAM_RAYS:(n + 1) * SONAR_BEAM_RAYS])))
                for n in range(len(SONAR_DISCS))]

    # time ------------------------------------------------------------------------------------------

    def _integrate(self, h: float) -> None:
        if h <= 0:
            return
        if (self.target_v or self.target_w) and self.time - self._last_command_t > self.watchdog_s:
            self.target_v = self.target_w = 0.0  # ARCOS watchdog: no command for 2 s
            self.watchdog_stops += 1
        v0, w0 = self.v, self.w
        self.v = _ramp(self.v, self.target_v, self.trans_accel, self.trans_decel, h)
        self.w = _ramp(self.w, self.target_w, self.rot_accel, self.rot_decel, h)
        v = (v0 + self.v) / 2.0 / 1000.0
        w = math.radians((w0 + self.w) / 2.0)
        self._move_truth(v, w, h)
        self.odometry = advance_pose(self.odometry, v * h * 1000.0, w * h)

    def _tick(self) -> None:
        if self.state != OPEN:
            return
        f = self.factors
        left, right = self.wheel_speeds
        stall_bumpers = (int(self.stall[0]) | (self.rear_bumpers & 0x7F) << 1 | int(self.stall[1]) << 8
                         | (self.front_bumpers & 0x7F) << 9)
        flags = (FLAG_MOTORS_ENABLED if self.motors_enabled else 0) | (FLAG_SONAR_MASK if self.sonar_on else 0) | (
            FLAG_ESTOP if self.estop else 0)
        sonars = tuple((n, round(r / f.range_mm)) for n, r in enumerate(self.sonar_ranges_mm())) \
            if self.sonar_on else ()
        th = round(self.odometry.theta / f.angle_rad) % 4096
        dv = round(self.battery_v * 10)
        sip = Sip(moving=bool(self.v or self.w), x=round(self.odometry.x / f.dist_mm),
                  y=round(self.odometry.y / f.dist_mm), th=th, left_vel=round(left * 1000 / f.vel_mm_s),
                  right_vel=round(right * 1000 / f.vel_mm_s),
                  battery_dv=dv, stall_bumpers=stall_bumpers, control=th, flags=flags, sonars=sonars,
                  battery_x10=dv, charge_state=0, rot_vel=round(self.w * 10), fault_flags=0)
        self._emit(frame(encode_sip(sip)))


def _ramp(value: float, target: float, accel: float, decel: float, h: float) -> float:
    """Move ``value`` toward ``target``: ``accel`` while speeding up, ``decel`` while slowing down."""
    speeding_up = abs(target) > abs(value) and target * value >= 0
    step = (accel if speeding_up else decel) * h
    return value + max(-step, min(step, target - value))
