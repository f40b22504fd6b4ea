"""Every command's seed and length options: a bad value is argparse's exit 2 naming the option."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from onboard.cli import build_parser, main
from onboard.cli.args import number_list_values, picture_path

SEEDED = [["sim", "mission"], ["sim", "campaign"], ["sim", "servo"], ["sim", "device", "create2"], ["demo"],
          ["bench", "render"], ["bench", "perception"], ["bench", "localize"]]


@pytest.mark.parametrize("command", SEEDED, ids=" ".join)
@pytest.mark.parametrize("value", ["-1", "two", "1.5"])
def test_a_seed_is_an_integer_at_least_zero(command: list[str], value: str, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        main([*command, "--seed", value])
    err = capsys.readouterr().err
    assert exc.value.code == 2 and "argument --seed" in err and "integer >= 0" in err and "Traceback" not in err


@pytest.mark.parametrize("value", ["0", "-3", "nan", "inf", "far"])
def test_a_campaign_route_is_a_positive_length(value: str, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["sim", "campaign", "--route-m", value])
    assert exc.value.code == 2 and "argument --route-m" in capsys.readouterr().err


WRITING = [["demo"], ["sim", "mission"], ["sim", "campaign", "--missions", "1"]]


@pytest.mark.parametrize("command", WRITING, ids=" ".join)
def test_an_output_directory_that_cannot_be_made_is_exit_2_before_any_work(
        command: list[str], tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    a_file = tmp_path / "pictures"
    a_file.write_text("not a directory")
    for out, why in ((a_file, "a file is there"), (a_file / "sub", "Not a directory")):
        assert main([*command, "--out", str(out)]) == 2
        err = capsys.readouterr().err
        assert f"--out {out}" in err and why in err and "maps" not in err  # no mapping started
    assert a_file.read_text() == "not a directory"


@pytest.mark.parametrize("argv", [["sim", "campaign", "--missions", "0"], ["sim", "campaign", "--jobs", "-2"],
                                  ["bench", "render", "--frames", "0"], ["bench", "render", "--views", "many"]],
                         ids=" ".join)
def test_a_count_is_an_integer_at_least_one(argv: list[str], capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2 and f"argument {argv[2]}" in capsys.readouterr().err


PICTURE_OPTIONS = [["geometry", "a.png", "b.png", "--draw"], ["map", "draw", "m.sqlite", "-o"],
                   ["plot", "run.jsonl", "-o"], ["sim", "servo", "--plot"], ["bench", "localize", "--plot"],
                   ["bench", "render", "--preview"]]


@pytest.mark.parametrize("command", PICTURE_OPTIONS, ids=" ".join)
@pytest.mark.parametrize(("name", "why"), [
    ("", "is a directory"), ("out.jpgx", "'.jpgx' is not a picture format"), ("x.foo", "'.foo' is not a picture"),
    ("noext", "no suffix"), ("missing/x.png", "does not exist; create it first")])
def test_every_picture_output_is_checked_before_any_work(command: list[str], name: str, why: str, tmp_path: Path,
                                                         capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / name if name else tmp_path
    with pytest.raises(SystemExit) as exc:
        main([*command, str(out)])
    err = capsys.readouterr().err
    assert exc.value.code == 2 and f"argument {command[-1]}" in err and why in err and "Traceback" not in err, err
    assert ".png, .jpg or .jpeg" in err or "missing" in name
    assert not (tmp_path / "missing").exists() and sorted(tmp_path.iterdir()) == []  # nothing made


@pytest.mark.parametrize("name", ["out.png", "OUT.JPG", "a.b.jpeg"])
def test_a_picture_in_an_existing_directory_is_accepted(name: str, tmp_path: Path) -> None:
    assert picture_path(str(tmp_path / name)) == tmp_path / name


@pytest.mark.parametrize("value", ["nan,1,1,1", "-500,300,160,120", "300,inf,160,120", "300,300,0,120", "1,2,3",
                                   "fx,fy,cx,cy"])
def test_intrinsics_are_four_finite_positive_numbers(value: str, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["geometry", "a.png", "b.png", f"--intrinsics={value}"])  # '=': argparse takes a leading '-'
    err = capsys.readouterr().err
    assert exc.value.code == 2 and "argument --intrinsics" in err and "four numbers > 0" in err, err


@pytest.mark.parametrize("value", ["-500,1,1,1", "-500,300,160,120", "-nan,1,1,1", "-.5,1,1,1", "nan,1,1,1"])
def test_intrinsics_starting_with_a_minus_are_checked_not_taken_for_an_option(
        value: str, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["geometry", "a.png", "b.png", "--intrinsics", value])  # a space, no '='
    err = capsys.readouterr().err
    assert exc.value.code == 2 and "expected one argument" not in err, err
    assert f"intrinsics {value!r}: expected FX,FY,CX,CY, four numbers > 0" in err, err


def test_a_negative_pose_after_a_space_is_a_pose() -> None:
    args = build_parser().parse_args(number_list_values(["snap", "--config", "c.yaml", "-o", "g.png",
                                                         "--pose", "-1.5,2,-90"]))
    assert (args.pose.x, args.pose.y, args.pose.theta) == (-1.5, 2.0, pytest.approx(-math.pi / 2))


def test_only_number_list_options_are_joined_with_their_value() -> None:
    argv = ["geometry", "--intrinsics", "-1,2,3,4", "--seed", "-1", "--pose", "--json", "-v"]
    assert number_list_values(argv) == ["geometry", "--intrinsics=-1,2,3,4", "--seed", "-1", "--pose", "--json",
                                        "-v"]


@pytest.mark.parametrize("value", ["-5", "nan", "0", "inf", "soon"])
def test_run_max_seconds_is_a_positive_duration_checked_before_anything_opens(
        value: str, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["run", "--config", "no-such-config.yaml", "--mode", "map", f"--max-seconds={value}"])
    err = capsys.readouterr().err
    assert exc.value.code == 2 and "argument --max-seconds" in err and "no-such-config" not in err, err


@pytest.mark.parametrize(("argv", "k"), [(["demo"], 1.0), (["sim", "mission"], 1.0), (["sim", "campaign"], 1.0),
                                         (["run", "--config", "c.yaml", "--mode", "map"], 0.0),
                                         (["sim", "campaign", "--cpu-scale", "0"], 0.0)], ids=str)
def test_simulated_missions_charge_this_computers_compute_unless_told(argv: list[str], k: float) -> None:
    """Issue 13: missions, campaigns and the demo charge perception's time (K = 1) by default;
    K = 0 (free, reproducible) on request, and for `run`, whose sim runs reproduce by default."""
    assert build_parser().parse_args(argv).cpu_scale == k
