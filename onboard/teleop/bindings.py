"""Teleop bindings as pure functions: keys and gamepad events -> (v, omega).

Keyboard: the bindings of ROS ``teleop_twist_keyboard`` (a US layout)::

       u    i    o          forward-left   forward   forward-right
       j    k    l          turn left      stop      turn right
       m    ,    .          back-right*    back      back-left*

    q/z : speeds x1.1 / x0.9      w/x : linear only      e/c : angular only
    k, space or any other key : stop          Ctrl-C : quit

(*) as in teleop_twist_keyboard, ``m`` reverses with a right turn (omega < 0) and ``.`` with a left
turn, so the robot's rear swings toward the key.

Gamepad: Linux evdev codes (linux/input-event-codes.h). A deadman button must be held to drive;
the left stick's Y axis gives v (up = forward) and its X axis gives omega (left = turn left).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple


class Twist(NamedTuple):
    """A teleop command: forward speed ``v`` (m/s) and turn rate ``omega`` (rad/s, + = left)."""

    v: float
    omega: float


#: motion keys -> (forward sign, turn sign)
MOVE_KEYS: dict[str, tuple[int, int]] = {
    "u": (1, 1), "i": (1, 0), "o": (1, -1),
    "j": (0, 1), "k": (0, 0), "l": (0, -1),
    "m": (-1, -1), ",": (-1, 0), ".": (-1, 1),
}

#: speed keys -> (factor on the linear speed, factor on the angular speed)
SPEED_KEYS: dict[str, tuple[float, float]] = {
    "q": (1.1, 1.1), "z": (0.9, 0.9),
    "w": (1.1, 1.0), "x": (0.9, 1.0),
    "e": (1.0, 1.1), "c": (1.0, 0.9),
}

#: keys that end a keyboard teleop session (Ctrl-C, Ctrl-D when the terminal passes them through)
QUIT_KEYS = frozenset({"\x03", "\x04"})

HELP = """\
Moving around:      u i o / j k l / m , .
q/z : increase/decrease both speeds by 10%
w/x : linear speed only      e/c : angular speed only
k, space, any other key : stop      no key for {timeout:g} s : stop
Ctrl-C : quit"""


@dataclass
class KeyState:
    """The keyboard teleop state machine: current motion, speed scales and the last key time.

    ``speed`` and ``turn`` start at half of ``max_v`` / ``max_omega`` and are scaled by the speed
    keys, never beyond the maxima. A motion lasts ``key_timeout_s`` after its key (key repeat
    keeps it alive); then the command is stop.
    """

    max_v: float
    max_omega: float
    key_timeout_s: float = 0.5
    speed: float = -1.0
    turn: float = -1.0
    motion: tuple[int, int] = (0, 0)
    last_key_t: float = -float("inf")
    quit: bool = False

    def __post_init__(self) -> None:
        if self.speed < 0:
            self.speed = self.max_v / 2.0
        if self.turn < 0:
            self.turn = self.max_omega / 2.0

    def press(self, key: str, now: float) -> None:
        """Apply one key pressed at time ``now``."""
        if key in QUIT_KEYS:
            self.quit = True
            self.motion = (0, 0)
        elif key in MOVE_KEYS:
            self.motion = MOVE_KEYS[key]
        elif key in SPEED_KEYS:
            fv, fw = SPEED_KEYS[key]
            self.speed = min(self.max_v, self.speed * fv)
            self.turn = min(self.max_omega, self.turn * fw)
        else:
            self.motion = (0, 0)
        self.last_key_t = now

    def command(self, now: float) -> Twist | None:
        """The command at ``now``: None (stop) when quit, stopped, or no key for the timeout."""
        if self.quit or self.motion == (0, 0) or now - self.last_key_t > self.key_timeout_s:
            return None
        return Twist(self.motion[0] * self.speed, self.motion[1] * self.turn)


# gamepad ----------------------------------------------------------------------------------------

EV_KEY = 0x01
EV_ABS = 0x03
ABS_X = 0x00
ABS_Y = 0x01
ABS_RX = 0x03
ABS_RY = 0x04
BTN_SOUTH = 0x130
BTN_EAST = 0x131
BTN_TL = 0x136
BTN_TR = 0x137


@dataclass(frozen=True)
class AxisRange:
    """An absolute axis' reported range (evdev ``absinfo`` min/max)."""

    minimum: int = -32768
    maximum: int = 32767

    def unit(self, value: int, deadzone: float) -> float:
        """``value`` mapped to [-1, 1] about the range's centre; |x| < deadzone -> 0, rescaled beyond."""
        half = (self.maximum - self.minimum) / 2.0
        if half <= 0:
            return 0.0
        x = (value - (self.maximum + self.minimum) / 2.0) / half
        x = max(-1.0, min(1.0, x))
        if abs(x) < deadzone:
            return 0.0
        return (abs(x) - deadzone) / (1.0 - deadzone) * (1.0 if x > 0 else -1.0)


@dataclass(frozen=True)
class GamepadBindings:
    """Which codes drive: the deadman button and the two stick axes (defaults: LB, left stick)."""

    deadman: int = BTN_TL
    axis_v: int = ABS_Y
    axis_omega: int = ABS_X
    invert_v: bool = True  # sticks report up as negative
    invert_omega: bool = True  # and left as negative; omega > 0 turns left
    deadzone: float = 0.1


@dataclass
class GamepadState:
    """The gamepad teleop state machine fed with evdev (type, code, value) events."""

    max_v: float
    max_omega: float
    bindings: GamepadBindings = GamepadBindings()
    ranges: dict[int, AxisRange] | None = None
    held: bool = False
    stick_v: float = 0.0
    stick_omega: float = 0.0
    connected: bool = True

    def apply(self, ev_type: int, code: int, value: int) -> None:
        """Apply one input event."""
        b = self.bindings
        if ev_type == EV_KEY and code == b.deadman:
            self.held = value != 0  # 1 press, 2 autorepeat, 0 release
        elif ev_type == EV_ABS and code in (b.axis_v, b.axis_omega):
            unit = (self.ranges or {}).get(code, AxisRange()).unit(value, b.deadzone)
            if code == b.axis_v:
                self.stick_v = -unit if b.invert_v else unit
            else:
                self.stick_omega = -unit if b.invert_omega else unit

    def disconnect(self) -> None:
        """The device went away: stop, and stay stopped."""
        self.connected = False
        self.held = False

    def command(self) -> Twist | None:
        """None (stop) unless connected and the deadman is held; else the scaled stick position."""
        if not (self.connected and self.held):
            return None
        return Twist(self.stick_v * self.max_v, self.stick_omega * self.max_omega)
