"""``onboard run``: the real-time loop on a robot (what the systemd service runs)."""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

from onboard.app import LoopSettings, RunResult, goal_query, run_mapping, run_navigation
from onboard.cli.args import CPU_SCALE_HELP, config_overrides, cpu_scale, positive_seconds
from onboard.cli.output import emit_json, progress, status, table
from onboard.cli.robots import close_configured, open_configured
from onboard.config import Config, load_config
from onboard.errors import InputFileError, UserInputError
from onboard.runlog import default_runlog_path
from onboard.service import Notifier, StopOnSignals
from onboard.team.ingest import join_team
from onboard.teleop.source import TeleopSource
from onboard.vision.camera import CameraModel
from onboard.vision.features import read_image
from onboard.vision.mapping import Mapper
from onboard.vision.mapstore import MapStore, camera_from_dict
from onboard.web.session import start_live_view

DESCRIPTION = """\
Run the robot's real-time loop (what the systemd service runs).

  --mode map       drive the robot by teleop (keyboard over SSH, a gamepad, or a script of
                   timed commands); every frame is localized in the map or added to it, and
                   the map file grows as it goes
  --mode navigate  localize, plan and drive to the place shown in --goal IMAGE (or to the
                   view of a map vertex, --goal-vertex N)

A config whose camera is 'sim' (configs/sim-*.yaml) runs the same loop in the rendered world,
with the robot's protocol simulator standing in for the robot, on a simulated clock unless
--real-time is given. SIGTERM, SIGINT or SIGHUP ends a run cleanly: the motors stop, the map
and the run log are closed."""

TELEOP_SCRIPT = """\
teleop script (--teleop script:FILE), CSV with a header row or YAML (a list, or a mapping
with 'commands:'); v in m/s, omega in rad/s (+ turns left), one command a row, either
  duration             the commands run one after the other from the start, or
  t_start [duration]   seconds from the start (increasing); without a duration a command
                       lasts until the next row's t_start, and the last row must be a stop
                       (v = omega = 0); gaps between rows mean stop
e.g. (CSV)                         or (YAML)
  duration,v,omega                   - {duration: 3.0, v: 0.2, omega: 0.0}
  3.0,0.2,0.0                        - {duration: 1.5, v: 0.0, omega: 0.6}
  1.5,0.0,0.6
The robot stops when the script ends; the run ends then (or at --max-seconds)."""

#: a simulated robot's map without --map: this file in the run log's directory
SIM_MAP_NAME = "sim-map.sqlite"


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser("run", help="run the robot: teleop mapping or navigation to a goal image",
                       description=DESCRIPTION, epilog=TELEOP_SCRIPT,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--config", required=True, help="robot config (configs/create.yaml, configs/p3at.yaml, ...)")
    config_overrides(p)
    p.add_argument("--mode", choices=("map", "navigate"), required=True,
                   help="map: drive by teleop, build the map; navigate: drive to --goal (or --goal-vertex) by the map")
    p.add_argument("--map", metavar="FILE", help="map file (default: the config's map.file; for a sim config "
                                                 f"{SIM_MAP_NAME} in the run log's directory, runs/ by default)")
    goal = p.add_mutually_exclusive_group()
    goal.add_argument("--goal", help="navigate: the goal image (a photo of the place to drive to; see onboard snap)")
    goal.add_argument("--goal-vertex", type=_vertex, metavar="N",
                      help="navigate: drive to the view of map vertex N instead of a goal image (onboard map info)")
    p.add_argument("--goal-config", help="navigate: config of the camera that took the goal image "
                                         "(default: the camera that created the map)")
    p.add_argument("--teleop", default="keyboard", metavar="SOURCE",
                   help="map: keyboard (default), gamepad[:/dev/input/eventN], script:FILE (timed v, omega: "
                        "the format is below) or web (the --web page's pad)")
    p.add_argument("--web", metavar="[HOST:]PORT",
                   help="serve the live view (camera, servo, path, trajectory, map) here; default host 127.0.0.1; "
                        "overrides the config's web.listen")
    p.add_argument("--max-seconds", type=positive_seconds, metavar="SECONDS",
                   help="end cleanly after this many seconds (simulated seconds on a sim config's clock)")
    p.add_argument("--runlog", help="run log (JSON lines; default runs/<mode>-<time>.jsonl or $LOGS_DIRECTORY)")
    p.add_argument("--real-time", action="store_true", help="sim configs: run on the wall clock")
    p.add_argument("--cpu-scale", type=cpu_scale, default=0.0, metavar="K",
                   help=f"sim configs on the simulated clock: {CPU_SCALE_HELP} (default 0: a run reproduces)")
    p.add_argument("--json", action="store_true", help="print one JSON document at the end")
    p.set_defaults(handler=_run)


def _vertex(text: str) -> int:
    """A map vertex id: an integer >= 0."""
    try:
        vertex = int(text)
    except ValueError:
        vertex = -1
    if vertex < 0:
        raise argparse.ArgumentTypeError(f"{text!r}: a map vertex id is an integer >= 0")
    return vertex


def _check_goal_vertex(map_path: Path, vertex: int) -> None:
    """Refuse a vertex the map does not have before any device opens."""
    with MapStore.open(map_path, readonly=True) as store:
        n = store.counts()["vertices"]
    if vertex >= n:
        raise UserInputError(f"--goal-vertex {vertex}: {map_path} has no vertex {vertex} "
                             f"({n} vertices: 0..{n - 1})" if n else f"--goal-vertex {vertex}: {map_path} is empty")


def _teleop(spec: str, cfg: Config) -> TeleopSource:
    max_v, max_w = cfg.robot.max_speed_m_s, cfg.robot.max_turn_rate_rad_s
    kind, _, arg = spec.partition(":")
    if kind == "script":
        from onboard.teleop.scripted import ScriptedTeleop
        if not arg:
            raise InputFileError("--teleop script:FILE needs a file")
        return ScriptedTeleop.from_file(arg)
    if kind == "gamepad":
        from onboard.teleop.gamepad import GamepadTeleop
        return GamepadTeleop.open(max_v, max_w, path=arg or None)
    if kind == "keyboard":
        if not sys.stdin.isatty():
            raise UserInputError("--teleop keyboard needs a terminal on stdin (use gamepad or script:FILE)")
        from onboard.teleop.keyboard import KeyboardTeleop
        source = KeyboardTeleop(max_v, max_w)
        progress(source.help)
        return source
    raise UserInputError(f"--teleop {spec!r}: use keyboard, gamepad[:DEVICE], script:FILE or web (with --web)")


def _run(args: argparse.Namespace) -> int:
    # the stop signals are handled from the start: one that comes while the robot is being opened
    # is recorded, the devices are stopped and closed by the finally below, and the loop (whose
    # own handlers see the recorded signal) stops before its first tick; exit 0, as mid-run
    with StopOnSignals(lambda reason: None):
        return _run_robot(args)


def _run_robot(args: argparse.Namespace) -> int:
    cfg = load_config(args.config, args.overrides)
    runlog = Path(args.runlog) if args.runlog else default_runlog_path(args.mode)
    map_path = _map_path(args, cfg, runlog)
    if args.mode == "navigate":
        if args.goal is None and args.goal_vertex is None:
            raise UserInputError("--mode navigate needs --goal IMAGE or --goal-vertex N")
        if args.goal_vertex is not None and args.goal_config:
            raise UserInputError("--goal-config describes the camera of a --goal image; a --goal-vertex has its own")
        if not map_path.is_file():
            raise InputFileError(f"{map_path}: no such map file (build one with --mode map)")
        if args.goal is not None:
            read_image(args.goal)  # a bad goal file is an input error before any device opens
        else:
            _check_goal_vertex(map_path, args.goal_vertex)
    listen = args.web or cfg.web.listen
    web_teleop = args.mode == "map" and args.teleop == "web"
    if web_teleop and not listen:
        raise UserInputError("--teleop web needs the web view: add --web [HOST:]PORT (or set web.listen)")
    if web_teleop and cfg.camera.kind == "sim" and not args.real_time:
        raise UserInputError("--teleop web on a sim config needs --real-time (a person drives on the wall clock)")
    teleop = _teleop(args.teleop, cfg) if args.mode == "map" and not web_teleop else None
    if args.cpu_scale and (args.real_time or cfg.camera.kind != "sim"):
        raise UserInputError("--cpu-scale charges compute on the simulated clock: a sim config without --real-time")
    robot, clock, rig = open_configured(cfg, real_time=args.real_time)
    live = None
    try:
        if listen:
            live = start_live_view(cfg, listen, clock, map_path=map_path, web_teleop=web_teleop)
            teleop = live.teleop if web_teleop else teleop
            progress(f"live view: {live.server.url}")
    except BaseException:
        close_configured(robot, rig)
        raise
    settings = LoopSettings(clock, simulated=rig is not None, max_seconds=args.max_seconds, runlog_path=runlog,
                            notifier=Notifier.from_env(), on_status=None if args.json else status,
                            handle_signals=True, cpu_scale=args.cpu_scale,
                            telemetry=live.telemetry if live is not None else None)
    try:
        mapper = Mapper.open(map_path, dataclasses.replace(cfg, robot=robot.cfg.robot))
        try:
            if teleop is not None:
                with join_team(cfg, mapper) as team:
                    result = run_mapping(robot, mapper, teleop, settings, team.after_job if team else None)
            elif args.goal_vertex is not None:
                result = run_navigation(robot, mapper, mapper.view_of(args.goal_vertex), settings,
                                        goal_label=f"vertex {args.goal_vertex}")
            else:
                goal_cam = (CameraModel.from_config(load_config(args.goal_config).camera)
                            if args.goal_config else camera_from_dict(mapper.store.meta["camera"]))
                goal_image = read_image(args.goal)
                result = run_navigation(robot, mapper, goal_query(goal_image, goal_cam, cfg), settings,
                                        goal_label=Path(args.goal).name, goal_image=goal_image)
        finally:
            mapper.close()
    finally:
        close_configured(robot, rig)
        if teleop is not None:
            teleop.close()
        if live is not None:
            live.close()
    return _report(args, result, map_path)


def _map_path(args: argparse.Namespace, cfg: Config, runlog: Path) -> Path:
    """--map, else a robot's map.file; a simulated robot's map goes beside the run log (not into the
    current directory), one file for every simulated robot so that one maps and another navigates."""
    if args.map:
        return Path(args.map)
    if cfg.camera.kind == "sim":
        try:
            runlog.parent.mkdir(parents=True, exist_ok=True)  # the run log goes there too
        except OSError as err:
            raise UserInputError(f"--runlog {runlog}: cannot create its directory ({err.strerror})") from err
        return runlog.parent / SIM_MAP_NAME
    return Path(cfg.map.file)


def _report(args: argparse.Namespace, result: RunResult, map_path: Path) -> int:
    rep = result.report
    nav = result.navigation
    ok = rep.ok and (nav is None or nav.success)
    doc: dict[str, object] = {
        "mode": args.mode, "ok": ok, "reason": nav.reason if nav is not None else rep.reason,
        "map": str(map_path), "vertices": result.vertices, "features": result.features,
        "ticks": rep.ticks, "overruns": rep.overruns, "duration_s": round(rep.duration_s, 3),
        "rate_hz": round(rep.rate_hz, 2), "dropped_frames": rep.dropped_frames,
        "obs_age_p50_s": rep.obs_age_p50_s, "obs_age_p95_s": rep.obs_age_p95_s,
        "runlog": str(result.runlog) if result.runlog else None,
        "stages_ms": {k: dataclasses.asdict(v) for k, v in rep.stages.items()},
    }
    if nav is not None:
        doc.update(waypoints=nav.waypoints, replans=nav.replans, sweeps=nav.sweeps, hops=nav.hops, path=nav.path)
    if args.json:
        emit_json(doc)
    else:
        table([(k, v) for k, v in doc.items() if k != "stages_ms"])
        table([(name, s.p50_ms, s.p99_ms, s.max_ms) for name, s in rep.stages.items()],
              header=("stage", "p50 ms", "p99 ms", "max ms"))
    return 0 if ok else 1
