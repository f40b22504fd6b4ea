"""``onboard sim device``, ``onboard drive`` and ``onboard doctor`` as a user runs them (subprocesses)."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import cv2
import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[3]


def cli(*args: str, timeout: float = 60.0) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "onboard", *args], capture_output=True, text=True,
                          timeout=timeout, cwd=REPO)


@contextmanager
def sim_device(*args: str) -> Iterator[tuple[subprocess.Popen[str], str]]:
    with subprocess.Popen([sys.executable, "-m", "onboard", "sim", "device", *args], stdin=subprocess.PIPE,
                          stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=REPO) as proc:
        try:
            assert proc.stdout is not None
            first = proc.stdout.readline().strip()
            assert first, proc.stderr.read() if proc.stderr else ""
            yield proc, first
        finally:
            if proc.poll() is None:
                proc.kill()
            proc.wait(timeout=10)


def command(proc: subprocess.Popen[str], line: str) -> str | None:
    assert proc.stdin is not None and proc.stdout is not None
    proc.stdin.write(line + "\n")
    proc.stdin.flush()
    return proc.stdout.readline().strip() if line == "pose" else None


def test_create2_on_a_pty_driven_by_onboard_drive() -> None:
    with sim_device("create2", "--pty", "--seed", "3") as (proc, path):
        assert path.startswith("/dev/")
        done = cli("drive", "--config", "configs/create2.yaml", "--port", path, "--v", "0.2", "--w", "0.0",
                   "--for", "0.6", "--json")
        assert done.returncode == 0, done.stderr
        doc = json.loads(done.stdout)  # exactly one JSON document
        assert set(doc) >= {"odometry", "sensors", "corrupt_packets"}
        assert doc["sensors"]["mode"] == "safe" and doc["sensors"]["hazard"] is None
        truth = json.loads(command(proc, "pose") or "{}")
        assert doc["odometry"]["x"] > 0.05
        assert doc["odometry"]["x"] == pytest.approx(truth["x"], abs=0.005)
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=10) == 0


def test_p3at_on_tcp_and_a_bump_stops_the_drive() -> None:
    with sim_device("p3at", "--tcp", "127.0.0.1:0", "--subclass", "p3at-sh") as (proc, address):
        host, port = address.rsplit(":", 1)
        assert host == "127.0.0.1" and int(port) > 0
        command(proc, "bump both")
        done = cli("drive", "--config", "configs/p3at.yaml", "--port", f"socket://{address}", "--v", "0.1",
                   "--w", "0", "--for", "1.0", "--json")
        assert done.returncode == 1, done.stderr  # the job did not complete: a safety stop
        doc = json.loads(done.stdout)
        assert "bump" in doc["safety_stop"] and doc["sensors"]["bump_left"]
        assert abs(doc["odometry"]["x"]) < 0.02
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=10) == 0


def test_bad_input_exits_2() -> None:
    assert cli("drive", "--config", "no/such.yaml", "--v", "0", "--w", "0", "--for", "1").returncode == 2
    bad_for = cli("drive", "--config", "configs/create2.yaml", "--v", "0", "--w", "0", "--for", "-1")
    assert bad_for.returncode == 2 and "--for" in bad_for.stderr
    bad_tcp = cli("sim", "device", "create2", "--tcp", "nonsense")
    assert bad_tcp.returncode == 2 and "HOST:PORT" in bad_tcp.stderr
    assert cli("sim", "device", "create3", "--pty").returncode == 2


def test_missing_robot_is_exit_1_with_the_port_named() -> None:
    done = cli("drive", "--config", "configs/create2.yaml", "--port", "/dev/ttyNOPE3", "--v", "0", "--w", "0",
               "--for", "0.1")
    assert done.returncode == 1 and "/dev/ttyNOPE3" in done.stderr and "Traceback" not in done.stderr


def test_doctor_reports_what_was_found_and_how_to_fix(tmp_path: Path) -> None:
    frames = tmp_path / "frames"
    frames.mkdir()
    cv2.imwrite(str(frames / "a.png"), np.zeros((240, 320, 3), np.uint8))
    cfg = tmp_path / "robot.yaml"
    cfg.write_text(f"robot: {{kind: create2, port: /dev/ttyNOPE1, connect_timeout_s: 0.3}}\n"
                   f"pan: {{kind: fixed}}\ncamera: {{kind: replay, device: {frames}}}\n")
    done = cli("doctor", "--config", str(cfg), "--json")
    assert done.returncode == 1
    doc = json.loads(done.stdout)
    robot, pan, camera = doc["devices"]
    assert not robot["ok"] and "/dev/ttyNOPE1" in robot["found"] and "candidates" in robot["fix"]
    assert pan["ok"] and camera["ok"] and "320x240" in camera["found"]
    with sim_device("create1", "--tcp", "127.0.0.1:0") as (proc, address):
        cfg.write_text(f"robot: {{kind: create1, port: 'socket://{address}', baud: 57600}}\n"
                       f"pan: {{kind: sim}}\ncamera: {{kind: sim}}\n")
        done = cli("doctor", "--config", str(cfg))
        assert done.returncode == 0, done.stdout + done.stderr
        assert "create1 on socket://" in done.stdout and "mode safe" in done.stdout
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=10) == 0
