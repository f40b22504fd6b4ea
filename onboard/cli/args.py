"""Argument types the commands share: argparse names the option, says what is wrong and exits 2."""

from __future__ import annotations

import argparse
import math
import os
import re
from collections.abc import Sequence
from pathlib import Path

from onboard.errors import UserInputError
from onboard.vision.camera import CameraModel


def config_overrides(parser: argparse.ArgumentParser) -> None:
    """``--set KEY=VALUE`` (repeatable): a config key for this run, validated like the file's keys."""
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                        help="override one config key, e.g. --set control.loop_hz=10 or --set "
                             "camera.distortion=[0.1,0,0,0,0] (repeatable; the value is YAML)")


def seed(text: str) -> int:
    """A random seed: an integer >= 0 (numpy's generators take no negative seed)."""
    return _integer_at_least(text, 0, "a seed is an integer >= 0")


def count(text: str) -> int:
    """A number of things: an integer >= 1."""
    return _integer_at_least(text, 1, "an integer >= 1")


def _integer_at_least(text: str, least: int, what: str) -> int:
    try:
        value = int(text)
    except ValueError:
        value = least - 1
    if value < least:
        raise argparse.ArgumentTypeError(f"{text!r}: {what}")
    return value


def positive_metres(text: str) -> float:
    """A length in metres: a finite number > 0."""
    return _positive(text, "a length in metres, > 0")


def positive_seconds(text: str) -> float:
    """A duration in seconds: a finite number > 0."""
    return _positive(text, "a duration in seconds, a number > 0")


def _positive(text: str, what: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and value > 0.0):
        raise argparse.ArgumentTypeError(f"{text!r}: {what}")
    return value


def intrinsics(text: str) -> str:
    """``FX,FY,CX,CY``: checked when parsed (the image size, known later, completes the camera)."""
    try:
        CameraModel.from_string(text)
    except ValueError as err:
        raise argparse.ArgumentTypeError(str(err)) from None
    return text


#: options whose value is a comma-separated list of numbers, which may start with '-'
NUMBER_LIST_OPTIONS = ("--intrinsics", "--pose")
_NEGATIVE_START = re.compile(r"-[\d.]|-(nan|inf)", re.IGNORECASE)


def number_list_values(argv: Sequence[str]) -> list[str]:
    """``argv`` with ``--intrinsics -500,1,1,1`` joined into ``--intrinsics=-500,1,1,1``.

    argparse takes a word that starts with '-' for an option unless it is one plain negative
    number, so a list like ``-500,1,1,1`` after :data:`NUMBER_LIST_OPTIONS` would be "expected
    one argument"; joined, the option's type checks the value and names what is wrong with it.
    """
    out: list[str] = []
    words = list(argv)
    k = 0
    while k < len(words):
        word = words[k]
        if word in NUMBER_LIST_OPTIONS and k + 1 < len(words) and _NEGATIVE_START.match(words[k + 1]):
            out.append(f"{word}={words[k + 1]}")
            k += 2
            continue
        out.append(word)
        k += 1
    return out


#: the compute charge of simulated missions, campaigns and the demo: this computer's speed (issue 13)
SIM_CPU_SCALE = 1.0

CPU_SCALE_HELP = ("simulated runs: charge perception's measured CPU time times K (0 = free compute; "
                  "1 = this computer; 4 ~ a Raspberry Pi 4). With K > 0 a seed's run may differ from run to run: "
                  "the measured time varies, and with it the tick a result lands on; K = 0 is reproducible")
SIM_CPU_SCALE_HELP = f"{CPU_SCALE_HELP} (default {SIM_CPU_SCALE:g})"


def cpu_scale(text: str) -> float:
    """``--cpu-scale K``: a finite number >= 0."""
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and value >= 0.0):
        raise argparse.ArgumentTypeError(f"{text!r}: a CPU time factor, >= 0 (4 ~ a Raspberry Pi 4)")
    return value


def output_dir(text: str | None, option: str = "--out") -> Path | None:
    """Create the output directory ``text`` (None: no output) before any work, or say why not."""
    if text is None:
        return None
    path = Path(text)
    if path.exists() and not path.is_dir():
        raise UserInputError(f"{option} {text}: a file is there; give a directory")
    try:
        path.mkdir(parents=True, exist_ok=True)
        probe = path / ".onboard-write-test"
        probe.touch()
        probe.unlink()
    except OSError as err:
        raise UserInputError(f"{option} {text}: not a writable directory ({err.strerror or err})") from None
    return path


#: the picture formats every command that writes one can write (OpenCV and matplotlib both do)
PICTURE_SUFFIXES = (".png", ".jpg", ".jpeg")


def picture_path(text: str) -> Path:
    """A picture to write (``-o``, ``--draw``, ``--plot``): a .png/.jpg file in a writable directory.

    Checked when the arguments are parsed, before any work: the name must end in one of
    :data:`PICTURE_SUFFIXES` (so the file written is the file named), it must not be a
    directory, and its directory must already exist (nothing is created on the user's behalf).
    """
    path = Path(text)
    suffixes = f"{', '.join(PICTURE_SUFFIXES[:-1])} or {PICTURE_SUFFIXES[-1]}"
    if path.is_dir() or text.endswith(("/", os.sep)):
        raise argparse.ArgumentTypeError(f"{text!r} is a directory; give a picture file name ending in {suffixes}")
    if path.suffix.lower() not in PICTURE_SUFFIXES:
        got = f"'{path.suffix}' is not a picture format" if path.suffix else "no suffix"
        raise argparse.ArgumentTypeError(f"{text!r}: {got}; give a file name ending in {suffixes}")
    folder = path.parent
    if not folder.is_dir():
        raise argparse.ArgumentTypeError(f"{text!r}: the directory {str(folder)!r} does not exist; create it first")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise argparse.ArgumentTypeError(f"{text!r}: the directory {str(folder)!r} is not writable")
    return path
