"""``onboard calibrate camera``: intrinsics and distortion from chessboard views (:data:`DESCRIPTION`)."""

from __future__ import annotations

import argparse
import math
from pathlib import Path

from onboard.cli.args import config_overrides
from onboard.cli.output import emit_json, progress, table
from onboard.clock import RealClock
from onboard.config import Config, load_config
from onboard.configfile import update_config_file
from onboard.drivers import open_camera
from onboard.drivers.camera import IMAGE_SUFFIXES, ReplayEnded
from onboard.errors import InputFileError, UserInputError
from onboard.vision.calibration import Board, Calibration, ViewSelector, at_resolution, calibrate, detect_board
from onboard.vision.features import read_image

DESCRIPTION = """\
Camera intrinsics (fx, fy, cx, cy) and distortion from chessboard views, with OpenCV's
calibration. The views come from a folder of images (or a quoted pattern), or live from the
configured camera (--live: a view is taken each time the whole board is seen sharp in a new
pose). Blurred views and repeats of an earlier pose are rejected and listed with the reason.
--write CONFIG puts the result into the config's camera section in place, comments kept; a
calibration made at another resolution than the config's camera is scaled to it (same aspect
ratio) or refused."""


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser("camera", help="camera intrinsics and distortion from chessboard images",
                       description=DESCRIPTION)
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("images", nargs="?", metavar="FOLDER|PATTERN",
                     help="folder of chessboard images (png, jpg, ...) or a quoted pattern such as 'shots/left*.jpg'")
    src.add_argument("--live", action="store_true", help="take views from the configured camera (needs --config)")
    p.add_argument("--board", default="9x6", metavar="COLSxROWS", help="inner corners of the chessboard (default 9x6)")
    p.add_argument("--square-mm", type=float, default=25.0, metavar="S", help="square size in mm (default 25)")
    p.add_argument("--config", help="robot config: its camera for --live, its resolution for the result")
    config_overrides(p)
    p.add_argument("--views", type=int, default=15, metavar="N", help="--live: views to take (default 15)")
    p.add_argument("--max-seconds", type=float, default=120.0, metavar="S",
                   help="--live: give up after this long (default 120)")
    p.add_argument("--fix-aspect", action="store_true", help="hold fx = fy (square pixels; helps with few views)")
    p.add_argument("--write", metavar="CONFIG", help="update this config's camera section in place (comments kept)")
    p.add_argument("--json", action="store_true", help="print one JSON document")
    p.set_defaults(handler=_run)


def _images(spec: str) -> list[Path]:
    """The image files of a folder, or those a glob pattern names, sorted."""
    path = Path(spec)
    if path.is_dir():
        files = sorted(p for p in path.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
    elif path.exists():
        raise InputFileError(f"{spec}: give a folder of images or a quoted pattern ('shots/*.jpg'), not one file")
    else:
        files = sorted(p for p in path.parent.glob(path.name) if p.suffix.lower() in IMAGE_SUFFIXES)
    if not files:
        raise InputFileError(f"{spec}: no images there ({', '.join(IMAGE_SUFFIXES)})")
    return files


def _from_files(spec: str, board: Board, selector: ViewSelector, quiet: bool) -> None:
    for path in _images(spec):
        taken = selector.offer(detect_board(read_image(path), board, path.name))
        if not quiet:
            progress(f"{path.name}: {'taken' if taken else selector.rejected[-1].reason}")


def _live(cfg: Config, board: Board, selector: ViewSelector, args: argparse.Namespace) -> None:
    """Views from the camera: a webcam's newest frame each time (its thread reads them as they come);
    a replay's frames each in turn, however long the detection takes (a recording has no "now": paced
    in real time, a busy machine skipped most of them), until it ends."""
    clock = RealClock()
    replay = cfg.camera.kind == "replay"
    camera = open_camera(cfg.camera, clock=clock, threaded=not replay)
    ended: str | None = None
    try:
        end = clock.now() + args.max_seconds
        seen = -1
        while len(selector.accepted) < args.views and clock.now() < end:
            frame = camera.latest()
            if frame.seq == seen:
                if replay:
                    camera.pump()
                else:
                    clock.sleep(0.02)
                continue
            seen = frame.seq
            view = detect_board(frame.image, board, f"frame {frame.seq}", fast=True)
            if selector.offer(view) and not args.json:
                progress(f"view {len(selector.accepted)}/{args.views} taken (frame {frame.seq}); move the board")
    except ReplayEnded as err:
        ended = str(err)
    finally:
        camera.close()
    if len(selector.accepted) < args.views and not args.json:
        progress(f"{ended or f'--max-seconds {args.max_seconds:g} reached'} with {len(selector.accepted)} views")


def _run(args: argparse.Namespace) -> int:
    if not (math.isfinite(args.max_seconds) and args.max_seconds > 0) or args.views < 1:
        raise UserInputError("--max-seconds must be a positive number of seconds and --views at least 1")
    board = Board.parse(args.board, args.square_mm)
    config_path = args.write or args.config
    if args.live and not args.config:
        raise UserInputError("--live needs --config (the camera to take the views from)")
    cfg = load_config(config_path, args.overrides) if config_path else None
    selector = ViewSelector()
    if args.live:
        assert cfg is not None
        _live(cfg, board, selector, args)
    else:
        _from_files(args.images, board, selector, args.json)
    measured = calibrate(selector.accepted, board, fix_aspect=args.fix_aspect)
    result = at_resolution(measured, cfg.camera.width, cfg.camera.height) if cfg is not None else measured
    if args.write:
        update_config_file(args.write, {"camera": result.camera_section()})
    _report(args, measured, result, selector)
    return 0


def _report(args: argparse.Namespace, measured: Calibration, result: Calibration, selector: ViewSelector) -> None:
    doc = {
        "board": args.board, "square_mm": args.square_mm,
        "views": len(selector.accepted),
        "rejected": [{"image": r.source, "reason": r.reason} for r in selector.rejected],
        "image_size": [measured.width, measured.height],
        "rms_px": round(measured.rms_px, 4),
        "per_view_rms_px": {name: round(err, 4) for name, err in measured.per_view_px},
        "camera": result.camera_section(),
        "scaled_from": list(result.scaled_from) if result.scaled_from else None,
        "written": args.write,
    }
    if args.json:
        emit_json(doc)
        return
    size = f"{result.width}x{result.height}"
    if result.scaled_from:
        size += f" (scaled from the images' {result.scaled_from[0]}x{result.scaled_from[1]})"
    table([("views", f"{len(selector.accepted)} used, {len(selector.rejected)} rejected"),
           ("RMS reprojection", f"{measured.rms_px:.3f} px"), ("size", size),
           ("fx, fy", f"{result.fx:.2f}, {result.fy:.2f} px"), ("cx, cy", f"{result.cx:.2f}, {result.cy:.2f} px"),
           ("distortion", ", ".join(f"{d:.5f}" for d in result.distortion) + "  (k1 k2 p1 p2 k3)")])
    table([(name, f"{err:.3f}") for name, err in measured.per_view_px], header=("view", "RMS px"))
    if selector.rejected:
        table([(r.source, r.reason) for r in selector.rejected], header=("rejected", "why"))
    if args.write:
        print(f"wrote the camera section of {args.write}")
    else:
        sec = result.camera_section()
        print("camera:   # paste into the robot config, or use --write CONFIG")
        for key, value in sec.items():
            print(f"  {key}: {value}")
