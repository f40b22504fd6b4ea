"""Teleoperation for mapping runs: keyboard over SSH, gamepad (evdev), or a script of timed commands.

:class:`onboard.teleop.source.TeleopSource` is the common interface; ``keyboard``, ``gamepad``
and ``scripted`` implement it; ``bindings`` holds the key and button maps as pure functions.
"""
