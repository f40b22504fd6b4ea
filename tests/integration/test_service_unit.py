"""The systemd unit and udev rules: `systemd-analyze verify`, and the rules agree with the unit."""

from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path

import pytest

SYSTEMD = Path(__file__).resolve().parents[2] / "systemd"
UNIT = SYSTEMD / "onboard@.service"
RULES = SYSTEMD / "99-onboard.rules"
SYSTEM_UNITS = Path("/lib/systemd/system")


def unit_settings() -> dict[str, list[str]]:
    out: dict[str, list[str]] = {}
    for line in UNIT.read_text().splitlines():
        if "=" in line and not line.lstrip().startswith(("#", "[")):
            key, _, value = line.partition("=")
            out.setdefault(key.strip(), []).append(value.strip())
    return out


@pytest.mark.skipif(shutil.which("systemd-analyze") is None or not SYSTEM_UNITS.is_dir(),
                    reason="systemd-analyze is not installed here")
def test_systemd_analyze_verify_accepts_the_unit(tmp_path: Path) -> None:
    root = tmp_path / "root"
    shutil.copytree(SYSTEM_UNITS, root / "usr/lib/systemd/system", symlinks=True)  # targets it depends on
    (root / "etc/systemd/system").mkdir(parents=True)
    shutil.copy(UNIT, root / "etc/systemd/system" / UNIT.name)
    exe = root / "opt/onboard/venv/bin/onboard"  # verify checks that ExecStart exists
    exe.parent.mkdir(parents=True)
    exe.write_text("#!/bin/sh\n")
    exe.chmod(0o755)
    for instance in ("create", "p3at"):
        proc = subprocess.run(["systemd-analyze", "verify", f"--root={root}", f"onboard@{instance}.service"],
                              capture_output=True, text=True, timeout=60)
        assert proc.returncode == 0, proc.stderr
        assert proc.stderr.strip() == "", proc.stderr  # no unknown keys, bad values or warnings


def test_unit_is_a_notify_service_that_does_not_restart_on_bad_input() -> None:
    s = unit_settings()
    assert s["Type"] == ["notify"] and s["NotifyAccess"] == ["main"] and s["WatchdogSec"]
    assert s["Restart"] == ["on-failure"] and s["RestartPreventExitStatus"] == ["2"]
    assert s["User"] == ["onboard"] and set(s["SupplementaryGroups"][0].split()) == {"dialout", "video", "input"}
    assert s["ExecStart"][0].startswith("/opt/onboard/venv/bin/onboard run --config /etc/onboard/%i.yaml --mode ")
    assert s["EnvironmentFile"] == ["-/etc/onboard/%i.env"]
    assert s["ProtectSystem"] == ["strict"] and s["DevicePolicy"] == ["closed"]


RULE_ITEM = re.compile(r'\s*([A-Z_]+)(\{[^}]+\})?\s*(==|!=|\+=|:=|=)\s*"([^"]*)"\s*(,|$)')
MATCH_KEYS = {"SUBSYSTEM", "SUBSYSTEMS", "KERNEL", "ATTR", "ATTRS", "ENV", "ACTION"}
ASSIGN_KEYS = {"SYMLINK", "GROUP", "MODE", "TAG", "OWNER"}


def parse_rules() -> list[list[tuple[str, str | None, str, str]]]:
    rules = []
    for n, line in enumerate(RULES.read_text().splitlines(), start=1):
        if not line.strip() or line.lstrip().startswith("#"):
            continue
        items, pos = [], 0
        while pos < len(line):
            m = RULE_ITEM.match(line, pos)
            assert m, f"{RULES.name}:{n}: cannot parse at column {pos + 1}: {line[pos:]!r}"
            items.append((m.group(1), m.group(2), m.group(3), m.group(4)))
            pos = m.end()
        rules.append(items)
    return rules


def test_udev_rules_parse_and_name_the_robot_devices() -> None:
    rules = parse_rules()
    links = set()
    for items in rules:
        for key, _, op, value in items:
            if op in ("==", "!="):
                assert key in MATCH_KEYS, key
            else:
                assert key in ASSIGN_KEYS, key
                if key == "MODE":
                    assert re.fullmatch(r"0[0-7]{3}", value)
                if key == "SYMLINK":
                    links.add(value)
        assert any(op == "==" for _, _, op, _ in items) and any(op != "==" for _, _, op, _ in items)
    assert {"robot/base-create", "robot/base-p3at", "robot/camera"} <= links
    phidget = [items for items in rules if ("ATTRS", "{idVendor}", "==", "06c2") in items]
    assert phidget and ("SUBSYSTEM", None, "==", "usb") in phidget[0]


def test_every_device_class_the_rules_name_is_allowed_by_the_unit() -> None:
    allowed = {v.split()[0] for v in unit_settings()["DeviceAllow"]}
    need = {"tty": {"char-ttyUSB", "char-ttyACM"}, "video4linux": {"char-video4linux"}, "usb": {"char-usb_device"}}
    for items in parse_rules():
        subsystem = next(v for k, _, op, v in items if k == "SUBSYSTEM" and op == "==")
        assert need[subsystem] <= allowed, subsystem
