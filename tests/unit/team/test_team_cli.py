"""The team's commands without the team extra, and their bad input: exit 2 with what to do."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from onboard.cli import main
from onboard.team.status import members

ROOT = Path(__file__).resolve().parents[3]
NO_ZENOH = "import sys; sys.modules['zenoh'] = None; from onboard.cli import main; sys.exit(main(sys.argv[1:]))"


def _run(*argv: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-c", NO_ZENOH, *argv], cwd=ROOT, capture_output=True, text=True,
                          timeout=120)


def test_without_zenoh_team_status_exits_2_with_the_install_command(tmp_path: Path) -> None:
    cfg = tmp_path / "robot.yaml"
    cfg.write_text("team:\n  enabled: true\n  name: t1\n")
    out = _run("team", "status", "--config", str(cfg))
    assert out.returncode == 2, out.stderr
    assert "Traceback" not in out.stderr and "pip" in out.stderr and "[team]" in out.stderr


def test_without_zenoh_sim_team_exits_2_with_the_install_command() -> None:
    out = _run("sim", "team", "--robots", "create,p3at", "--route-m", "4")
    assert out.returncode == 2 and "Traceback" not in out.stderr and "[team]" in out.stderr


@pytest.mark.parametrize(("argv", "needle"), [
    (["sim", "team", "--robots", "create"], "two or more of"),
    (["sim", "team", "--robots", "create,roomba"], "two or more of"),
])
def test_bad_robot_lists_exit_2(argv: list[str], needle: str, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2 and needle in capsys.readouterr().err


def test_team_status_of_a_config_without_a_team_exits_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    cfg = tmp_path / "robot.yaml"
    cfg.write_text("robot:\n  name: r1\n")
    assert main(["team", "status", "--config", str(cfg)]) == 2
    assert "team.enabled is false" in capsys.readouterr().err


@pytest.mark.parametrize(("team", "needle"), [
    ("name: wing/b", "team.name: 'wing/b' must be 1-64 letters"),
    ("listen: 127.0.0.1:7447", "team.listen: '127.0.0.1:7447' is not a Zenoh endpoint"),
    ("mode: client", "team.connect: a client needs a router"),
    ("ingest_per_job: 0", "team.ingest_per_job: 0 is out of range"),
    ("zenoh_config: /nonexistent/zenoh.json5", "no such file"),
])
def test_bad_team_sections_exit_2_naming_the_key(tmp_path: Path, team: str, needle: str,
                                                 capsys: pytest.CaptureFixture[str]) -> None:
    cfg = tmp_path / "robot.yaml"
    cfg.write_text(f"team:\n  enabled: true\n  {team}\n")
    assert main(["config", "check", str(cfg)]) == 2
    assert needle in capsys.readouterr().err


def test_behind_counts_the_others_own_vertices_a_member_lacks() -> None:
    answers = {"a": {"robot": "a", "vertices": 5, "held": {"a": 5, "b": 2}, "phase": "mapping"},
               "b": {"robot": "b", "vertices": 3, "held": {"b": 3, "a": 5}, "phase": "settled"}}
    found = {m.robot: m for m in members({"a", "b", "c"}, answers)}
    assert (found["a"].behind, found["a"].holds) == (1, 7)  # lacks one of b's 3
    assert (found["b"].behind, found["b"].holds) == (0, 8)
    assert found["c"].behind is None and found["c"].alive  # alive, but it did not answer
