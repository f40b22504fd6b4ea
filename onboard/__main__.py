"""``python -m onboard``: the same as the ``onboard`` command."""

from onboard.cli import run

run()
