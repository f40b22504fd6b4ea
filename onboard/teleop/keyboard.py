"""Keyboard teleop over SSH: the terminal in cbreak mode, polled with select once a tick.

The terminal is put in cbreak mode (no echo, no line buffering; keys arrive one by one) and
restored on every exit path: ``close()``, the context manager, and an ``atexit`` backstop.
cbreak rather than full raw mode keeps the terminal's signal keys, so Ctrl-C is a SIGINT and
takes the same clean-stop path as ``systemctl stop`` (onboard.service.StopOnSignals), and
status lines written to stderr keep their newlines. If the terminal passes Ctrl-C or Ctrl-D
through as a byte, or closes (SSH dropped), the session is done. Reading never blocks: keys are
drained with ``select(..., 0)`` when the loop asks for the command.
"""

from __future__ import annotations

import atexit
import codecs
import contextlib
import os
import select
import sys
import termios
import tty

from onboard.errors import UserInputError
from onboard.teleop.bindings import HELP, KeyState, Twist
from onboard.teleop.source import TeleopSource


class KeyboardTeleop(TeleopSource):
    """teleop_twist_keyboard bindings on a terminal (``fd``: default stdin), speeds up to the maxima."""

    def __init__(self, max_v: float, max_omega: float, *, key_timeout_s: float = 0.5,
                 fd: int | None = None) -> None:
        self.fd = sys.stdin.fileno() if fd is None else fd
        if not os.isatty(self.fd):
            raise UserInputError("keyboard teleop needs a terminal, but stdin is not a tty "
                                 "(run it from an SSH session, or use a gamepad or a teleop script)")
        self.state = KeyState(max_v=max_v, max_omega=max_omega, key_timeout_s=key_timeout_s)
        self._decoder = codecs.getincrementaldecoder("utf-8")(errors="replace")
        self._saved: list | None = termios.tcgetattr(self.fd)  # type: ignore[type-arg]
        atexit.register(self.close)
        try:
            tty.setcbreak(self.fd, termios.TCSANOW)
        except BaseException:
            self.close()
            raise

    @property
    def help(self) -> str:
        """The key help text for the operator (the CLI prints it)."""
        return HELP.format(timeout=self.state.key_timeout_s)

    def command(self, now: float) -> Twist | None:
        self._drain(now)
        if self.state.quit:
            self._finish("operator quit")
        return self.state.command(now)

    def _drain(self, now: float) -> None:
        while self._saved is not None and not self.done:
            try:
                ready, _, _ = select.select([self.fd], [], [], 0)
                if not ready:
                    return
                data = os.read(self.fd, 256)
            except OSError:
                data = b""
            if not data:
                self.state.motion = (0, 0)
                self._finish("terminal closed")
                return
            for key in self._decoder.decode(data):
                self.state.press(key, now)

    def close(self) -> None:
        """Restore the terminal settings; safe twice."""
        saved, self._saved = self._saved, None
        if saved is None:
            return
        atexit.unregister(self.close)
        with contextlib.suppress(termios.error, OSError):  # the terminal is already gone
            termios.tcsetattr(self.fd, termios.TCSADRAIN, saved)
