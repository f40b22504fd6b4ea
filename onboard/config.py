"""YAML config -> frozen typed objects, validated in this one place.

A config file holds the sections ``robot``, ``camera``, ``pan``, ``vision``, ``control``,
``map`` and (for simulated robots) ``sim``. Every key has a type, a default and, where it
matters, a range or a set of choices, declared once on the dataclass field with :func:`spec`.
Unknown keys, wrong types and out-of-range values raise :class:`~onboard.errors.ConfigError`
naming the file, the dotted key and the bad value. ``--set dotted.key=value`` overrides are
parsed as YAML scalars and validated exactly like file values.
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
import re
import types
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, TypeVar

import yaml

from onboard.errors import ConfigError

T = TypeVar("T")


def spec(default: Any, *, lo: float | None = None, hi: float | None = None,
         lengths: tuple[int, ...] | None = None, doc: str = "") -> Any:
    """A config field with a default, an inclusive range [lo, hi], allowed list ``lengths`` and a doc."""
    if isinstance(default, list):
        default = tuple(default)
    return field(default=default, metadata={"lo": lo, "hi": hi, "lengths": lengths, "doc": doc})


def section(cls: type[T]) -> Any:
    """A nested config section whose defaults are the section's own defaults."""
    return field(default_factory=cls)


RobotKind = Literal["create1", "create2", "p3at"]


@dataclass(frozen=True)
class RobotConfig:
    """The mobile base: protocol, port and the kinematic limits the base class enforces."""

    kind: RobotKind = spec("create2", doc="create1 (OI v2), create2 (Roomba 600 OI) or p3at (ARCOS)")
    port: str = spec("/dev/robot/base",
                     doc="device or pty path, or a pyserial URL: socket://HOST:PORT (HOST:PORT, tcp://), loop://")
    baud: int = spec(115200, lo=300, hi=1_000_000)
    name: str = spec("robot", doc="robot name recorded in the map")
    wheel_base_m: float = spec(0.235, lo=0.05, hi=2.0, doc="distance between the wheels")
    max_speed_m_s: float = spec(0.3, lo=0.0, hi=1.5)
    max_turn_rate_rad_s: float = spec(1.0, lo=0.0, hi=6.0)
    max_accel_m_s2: float = spec(0.5, lo=0.01, hi=5.0)
    max_turn_accel_rad_s2: float = spec(2.0, lo=0.01, hi=20.0)
    command_timeout_s: float = spec(0.5, lo=0.05, hi=10.0,
                                    doc="host-side motion watchdog: stop when commands stop coming")
    connect_timeout_s: float = spec(3.0, lo=0.1, hi=60.0)
    receive_timeout_s: float = spec(1.0, lo=0.05, hi=60.0,
                                    doc="no valid packet from the base for this long = device lost")


@dataclass(frozen=True)
class MountConfig:
    """Where the camera sits on the robot: height, tilt (positive = looking down), offset."""

    height_m: float = spec(0.3, lo=0.0, hi=3.0)
    tilt_deg: float = spec(0.0, lo=-60.0, hi=60.0, doc="pitch about the camera x axis, + looks down")
    offset_x_m: float = spec(0.0, lo=-1.0, hi=1.0, doc="pan axis ahead of the robot centre")
    offset_y_m: float = spec(0.0, lo=-1.0, hi=1.0, doc="pan axis left of the robot centre")


CameraKind = Literal["v4l2", "replay", "sim"]


@dataclass(frozen=True)
class CameraConfig:
    """The webcam: source, resolution and the pinhole intrinsics K = [[fx,0,cx],[0,fy,cy],[0,0,1]]."""

    kind: CameraKind = spec("v4l2")
    device: str = spec("/dev/video0", doc="V4L2 index or path; a folder or video file for replay")
    width: int = spec(320, lo=16, hi=4096)
    height: int = spec(240, lo=16, hi=4096)
    fps: float = spec(15.0, lo=0.1, hi=240.0)
    fx: float = spec(300.0, lo=1.0, hi=20000.0)
    fy: float = spec(300.0, lo=1.0, hi=20000.0)
    cx: float = spec(160.0, lo=0.0, hi=4096.0)
    cy: float = spec(120.0, lo=0.0, hi=4096.0)
    distortion: tuple[float, ...] = spec((0.0, 0.0, 0.0, 0.0, 0.0), lengths=(4, 5, 8, 12, 14),
                                         doc="k1 k2 p1 p2 [k3 [k4 k5 k6 [s1 s2 s3 s4 [tx ty]]]] (OpenCV order)")
    frame_timeout_s: float = spec(2.0, lo=0.05, hi=60.0, doc="no frame for this long = camera lost")
    # measured (issue 12, hard world, mission 5 of the seed-1 campaign): the P3-AT's first view,
    # at the start's gain, found no place (too_few_matches); the same view at the settled gain
    # verifies 18 inliers, and with 1.5 s the mission reaches its goal
    warmup_s: float = spec(1.5, lo=0.0, hi=30.0,
                           doc="frames of the stream's first seconds are not localized: a webcam's auto-exposure "
                               "and white balance settle")
    mount: MountConfig = section(MountConfig)


PanKind = Literal["phidget", "sim", "fixed"]


@dataclass(frozen=True)
class PanConfig:
    """The pan servo that turns the camera (angle phi, + turns left), and its calibration."""

    kind: PanKind = spec("phidget")
    serial_number: int = spec(-1, lo=-1, hi=2**31 - 1, doc="Phidget serial, -1 = any")
    channel: int = spec(0, lo=0, hi=15)
    min_deg: float = spec(-90.0, lo=-180.0, hi=0.0)
    max_deg: float = spec(90.0, lo=0.0, hi=180.0)
    speed_deg_s: float = spec(120.0, lo=1.0, hi=2000.0, doc="velocity limit")
    accel_deg_s2: float = spec(600.0, lo=1.0, hi=50000.0)
    center_position: float = spec(90.0, lo=0.0, hi=360.0, doc="servo position at pan 0")
    position_per_deg: float = spec(1.0, lo=-10.0, hi=10.0, doc="servo units per degree; sign = direction")
    min_pulse_us: float = spec(600.0, lo=100.0, hi=4000.0)
    max_pulse_us: float = spec(2400.0, lo=100.0, hi=4000.0)
    failsafe_ms: int = spec(1000, lo=0, hi=60000, doc="servo disengages if the host stops; 0 = off")
    attach_timeout_s: float = spec(2.0, lo=0.05, hi=60.0)


@dataclass(frozen=True)
class SiftConfig:
    """OpenCV SIFT settings (cv2.SIFT_create)."""

    n_features: int = spec(0, lo=0, hi=100000, doc="0 = keep all")
    n_octave_layers: int = spec(3, lo=1, hi=10)
    contrast_threshold: float = spec(0.03, lo=0.0, hi=1.0)
    edge_threshold: float = spec(10.0, lo=1.0, hi=100.0)
    sigma: float = spec(1.6, lo=0.5, hi=5.0)
    # measured with `onboard bench recall` (issue 12): 300 lifts the real house frames at 320x240,
    # low contrast + blur + noise, from 80 to 300 features and their recall from 0/2 to 2/2
    feature_budget: int = spec(300, lo=0, hi=100000,
                               doc="a frame with fewer features is re-detected down to min_contrast_threshold "
                                   "and keeps its strongest this many; 0 = off")
    min_contrast_threshold: float = spec(0.005, lo=0.0, hi=1.0, doc="the floor of that re-detection")
    # measured (issue 12): the hard world's webcam (noise sigma 3.1 grey levels) gave views 5 cm apart
    # a median of 37 inliers at 0 and 58 at 0.35 (a 1.1 px blur); noise-free views 90 and 83
    denoise_per_noise: float = spec(0.35, lo=0.0, hi=1.0,
                                    doc="that re-detection first blurs the frame by this many px (Gaussian sigma) per "
                                        "grey level of its estimated sensor noise, so noise does not fill the "
                                        "budget; 0 = off")


@dataclass(frozen=True)
class KeyframeConfig:
    """Paper IV-B: add an image when it is similar to the last vertex but shares few features."""

    max_shared_features: int = spec(60, lo=0, hi=100000,
                                    doc="insert when inliers with the last vertex fall to this")
    # issue 12: in the hard world a view 5 cm from its keyframe verifies only ~80-100 inliers (plain
    # walls, blur, noise), so the absolute rule above inserted every frame (533 vertices ~6 cm apart);
    # 0.7 cut 8 m of it from 153 vertices to 23, but on the real TUM frames (tests/integration/map/
    # test_map_real.py) it left keyframes without an edge (5 vertices, 2 edges), so it is off by default
    shared_fraction: float = spec(0.0, lo=0.0, hi=1.0,
                                  doc="also insert only when the inliers fall to this fraction of the best any "
                                      "frame verified since the last insertion (sparse views); 0 = off")
    min_features: int = spec(20, lo=0, hi=100000, doc="frames with fewer features never become vertices")
    # issue 12: on the hard world's plain walls most frames are noise that verifies against
    # nothing, not even the frame before; each became an isolated vertex (74 of 181 in one loop)
    confirm_new_places: bool = spec(True, doc="a frame that verifies against no vertex becomes one only when it "
                                              "verifies against the frame before it (a real view, not noise)")
    require_link: bool = spec(False, doc="paper rule: only insert frames similar to the last inserted vertex")
    max_edge_candidates: int = spec(10, lo=1, hi=1000, doc="top-voted vertices verified for edges on insert")
    # issue 12: in the hard world's Create map identical radiators 10.5 m apart verified a 15-inlier
    # edge, and 30 of 100 random plans took it (the servo cannot drive it)
    odometry_gate_m: float = spec(5.0, lo=0.0, hi=10000.0,
                                  doc="no edge between keyframes of one mapping run that odometry puts farther apart "
                                      "than this plus odometry_drift times the distance driven between them; 0 = off")
    odometry_drift: float = spec(0.1, lo=0.0, hi=10.0, doc="odometry's position error per metre driven")


@dataclass(frozen=True)
class VisionConfig:
    """Features, matching and two-view geometry."""

    sift: SiftConfig = section(SiftConfig)
    ratio: float = spec(0.8, lo=0.1, hi=1.0, doc="Lowe's ratio test")
    ransac_method: Literal["accurate", "magsac", "ransac"] = spec(
        "accurate", doc="USAC_ACCURATE (LO, GC-RANSAC), USAC_MAGSAC or classic RANSAC")
    ransac_threshold_px: float = spec(1.5, lo=0.05, hi=20.0, doc="symmetric epipolar distance, px")
    ransac_confidence: float = spec(0.999, lo=0.5, hi=0.999999)
    ransac_max_iters: int = spec(2000, lo=10, hi=1000000)
    # measured with `onboard bench recall` (issue 12): frames of two different buildings verify at
    # most 9 inliers (400 pairs, every degradation); 15 keeps a margin of 6 and links more keyframes
    min_inliers: int = spec(15, lo=8, hi=100000, doc="a localization or an edge needs this many")
    max_candidates: int = spec(3, lo=1, hi=100, doc="top-voted vertices verified by RANSAC")
    # measured (issue 12): one poster (70-100 px) at an unmapped place verified 26-29 inliers
    # spanning 1.5-3.3 %; 1.4 % of the hard world's true mapping localizations span less than 5 %
    min_inlier_spread: float = spec(0.05, lo=0.0, hi=1.0,
                                    doc="a localization or an edge needs its inliers to span this share of the "
                                        "view (10-90 percentile box): a small patch is an object, not a place")
    direct_candidates: int = spec(3, lo=0, hi=100,
                                  doc="when none verifies, the best-voted this many are matched image to image "
                                      "(ratio test on the vertex's own features) and verified; 0 = off")
    # measured (issue 12, hard world, the other robot's views at 100 random poses in each robot's
    # map, bench places' draw): 10 of the 11 wrong places were direct matches of vertices with 2-5
    # votes (two looked at: the top corridor seen facing east, which no keyframe does, sent to the
    # bottom corridor's look-alike), as were 6 of the 58 right ones; with 6: wrong 9 -> 1 and
    # 2 -> 0, right 24 -> 21 and 34 -> 31;
    # bench recall unchanged (precision and recall 1.00 on all 10 real sets)
    min_direct_votes: int = spec(6, lo=0, hi=100000,
                                 doc="a vertex is matched image to image only with this many votes from the whole "
                                     "map's matching: fewer, and the match rests on features the map holds at "
                                     "several places (an identical fixture), which one view's ratio test passes")
    # measured (issue 12): no change on the real sets of bench recall; in bench perception's rendered
    # corridor it localized 39 of 60 held-out frames against 51 without, so it stays off
    pool_votes: bool = spec(False, doc="rank candidates by the votes of the vertex and its graph neighbours "
                                       "(a revisited place's votes split between neighbouring keyframes)")
    planar_motion_deg: float = spec(5.0, lo=0.0, hi=90.0,
                                    doc="robots on one floor: an E tilting the vertical more ranks lower; 0 = off")
    keyframe: KeyframeConfig = section(KeyframeConfig)


@dataclass(frozen=True)
class ControlConfig:
    """Four-stage epipolar servo (paper III-B): gains k1..k5 and stage thresholds."""

    loop_hz: float = spec(15.0, lo=0.5, hi=200.0)
    # defaults measured with `onboard sim servo` over gains and noise (issue 4 note)
    k1: float = spec(0.005, lo=0.0, hi=10.0, doc="stage 1: u2 = -k1 e_au   [rad/s per px]")
    k2: float = spec(0.005, lo=0.0, hi=10.0, doc="stage 2: u3 = -k2 (e_au - e_du)   [rad/s per px]")
    k3: float = spec(0.02, lo=0.0, hi=10.0, doc="stage 3: u1 = -k3 Err_pix   [m/s per px]")
    k4: float = spec(0.005, lo=0.0, hi=10.0, doc="stage 4: camera yaw rate -k4 Err_pix   [rad/s per px]")
    k5: float = spec(1.0, lo=0.0, hi=10.0, doc="stage 4: pan rate -k5 phi relative to the robot   [1/s]")
    e_au_threshold_px: float = spec(4.0, lo=0.01, hi=500.0)
    e_diff_threshold_px: float = spec(3.0, lo=0.01, hi=500.0, doc="e_au - e_du (stage 2) and err_rot (stage 4)")
    err_pix_threshold_px: float = spec(0.5, lo=0.01, hi=500.0)
    waypoint_err_pix_px: float = spec(6.0, lo=0.01, hi=500.0,
                                      doc="intermediate waypoint reached: stage 3 |Err_pix| below this")
    phi_threshold_deg: float = spec(1.0, lo=0.01, hi=90.0)
    settle_ticks: int = spec(3, lo=1, hi=1000, doc="a stage ends when its error stays below threshold this long")
    stage_timeout_s: float = spec(30.0, lo=0.1, hi=3600.0)
    min_matches: int = spec(12, lo=8, hi=10000, doc="fewer matches = view lost: sweep, then relocalize")
    plan_min_inliers: int = spec(50, lo=0, hi=100000,
                                 doc="plan over edges this strong (weaker ones only if the goal needs them); 0 = paper")
    # measured (issue 12, hard world, 8 missions on the same maps): in a traced mission a waypoint's
    # marginal view verified on one frame in 3-6 with the robot still (noise, auto-exposure), and
    # with 3 the servo lost it, the sweep found it and lost it again for a minute; with 6: 4/8
    # missions against 2/8, none lost that 3 reached
    lost_ticks: int = spec(6, lo=1, hi=1000, doc="consecutive unusable views (robot held still) before LOST")
    # issue 12, the hard campaign (seed 1, maps built once): 9 of its first 46 missions failed when
    # they needed a 4th re-plan; with 6, 3 of them reach their goals (7, 25, 26, after 5-6), 3 time
    # out at 600 s instead, 3 fail at the new limit; the 9 missions' wrong places 21 -> 29. The
    # other 37 never needed a 4th
    max_replans: int = spec(6, lo=0, hi=100,
                            doc="times the robot localizes again and re-plans (a waypoint lost, timed out, a bump) "
                                "before the run fails")
    # issue 12, the hard campaign's mission 13: stage 4 "reached" a goal view of 4-22 inliers (median
    # 13) 0.30 m / 4.9 deg off it. 15 = vision.min_inliers' default, what verifies a place
    goal_min_inliers: int = spec(15, lo=0, hi=100000,
                                 doc="the goal counts as reached only when the servo's last stage saw its view "
                                     "with a median of this many inliers (usable frames); fewer re-plans; 0 = any")
    # issue 12, the hard campaign's 8 missions on fixed maps: 3 timed out at a corner the other
    # camera sees poorly (8-24 inliers standing at its keyframes); hopping through it, 6/8 against
    # 4/8, and 7/8 with the goal hopped to as well. Only 1 m was tried: the corner's unfollowable
    # stretches are 0.1-0.7 m long
    hop_max_m: float = spec(1.0, lo=0.0, hi=10.0,
                            doc="a waypoint the servo cannot find or converge on is driven to by odometry when "
                                "the mapping run put it within this of the last waypoint reached; 0 = re-plan")
    # issue 12, the hard campaign's mission 28: a Create settled 0.69 m behind a P3-AT's goal view
    # down a corridor (Err_pix 0 +- 2 px there). Standing still, the median over 10 frames of the
    # metric baseline put goal cameras 0.2-0.5 m away within 1-2 cm (0.7 m: 0.82)
    goal_offset_m: float = spec(0.07, lo=0.0, hi=10.0,
                                doc="at the goal, when the cameras' heights differ: a settled servo whose metric "
                                    "baseline puts the goal camera farther than this drives the rest by odometry "
                                    "and servos again; 0 = never")
    filter_alpha: float = spec(0.3, lo=0.01, hi=1.0, doc="EMA weight of each new epipole sample; 1 = no filter")
    err_pix: Literal["flow", "max"] = spec("flow", doc="stage 3 Err_pix: FOE-signed mean disparity, or the paper's max")
    hold_camera_stage1: bool = spec(True, doc="stage 1 pans against the turn so the view stays (paper: false)")
    align_robot: bool = spec(True, doc="run stage 4 (turn the robot to the camera heading) at the goal")
    realign_threshold_px: float = spec(12.0, lo=0.0, hi=500.0,
                                       doc="stage 3 returns to stage 1 when e_au (heading) exceeds this; 0 = never")
    stall_timeout_s: float = spec(1.0, lo=0.05, hi=60.0, doc="loop watchdog: stop motors if a tick takes longer")
    max_observation_age_s: float = spec(0.6, lo=0.01, hi=10.0,
                                        doc="the servo stops when its latest view is older than this (capture to now)")


@dataclass(frozen=True)
class MapConfig:
    """The map file and its feature search index."""

    file: str = spec("map.sqlite")
    index: Literal["auto", "exact", "hnsw"] = spec("auto", doc="auto = exact below ann_threshold features")
    ann_threshold: int = spec(4000, lo=0, hi=10**9, doc="measured: HNSW search overtakes exact at ~3k features")
    db_rule: Literal["place", "paper"] = spec(
        "place", doc="feature match rule: ratio test vs a neighbour from another place, or the paper's 2-NN")
    hnsw_m: int = spec(12, lo=4, hi=64, doc="faiss HNSW links per node (memory vs recall)")
    hnsw_ef_search: int = spec(
        8, lo=4, hi=4096, doc="faiss HNSW search breadth (recall vs latency); 8 with the rescue below "
                              "(measured at 1M: recall 0.998), about 48 without it (0.96)")
    hnsw_ef_construction: int = spec(100, lo=4, hi=4096, doc="faiss HNSW build breadth (recall vs insert cost)")
    rescue_places: int = spec(
        4, lo=0, hi=64, doc="HNSW only: features that fail the match rule are searched again exactly among the "
                            "features of the frame's N most-matched places (0 = off)")
    rescue_max_features: int = spec(8000, lo=1, hi=10**6, doc="at most this many features in that exact search")


@dataclass(frozen=True)
class SimConfig:
    """Simulated robot (only for kind=sim devices and missions)."""

    seed: int = spec(0, lo=0, hi=2**31 - 1)
    start_x_m: float = spec(0.0, lo=-1000.0, hi=1000.0)
    start_y_m: float = spec(0.0, lo=-1000.0, hi=1000.0)
    start_theta_deg: float = spec(0.0, lo=-360.0, hi=360.0)
    image_noise: float = spec(0.0, lo=0.0, hi=50.0, doc="pixel noise sigma, grey levels")
    robot_radius_m: float = spec(0.17, lo=0.05, hi=1.0, doc="footprint radius for wall contact (bumps)")
    slip_std: float = spec(0.0, lo=0.0, hi=0.5, doc="relative wheel-slip noise on the true motion")
    pan_offset_deg: float = spec(0.0, lo=-45.0, hi=45.0, doc="simulated servo: true pan = scale * commanded + offset")
    pan_scale: float = spec(1.0, lo=0.5, hi=2.0, doc="simulated servo: true pan = scale * commanded + offset")
    world: Literal["default", "hard"] = spec(
        "default", doc="rendered world of missions: default (unique posters) or hard (plain walls, repeated "
                       "fixtures, lighting change, blur, noise, auto-exposure)")


@dataclass(frozen=True)
class WebConfig:
    """The live web view (``onboard run --web``): off unless ``listen`` is set."""

    listen: str = spec("", doc="[HOST:]PORT to serve the view on ('' = off; HOST defaults to 127.0.0.1)")
    token: str = spec("", doc="needed to drive from a non-loopback address ('' = a random one printed at start)")


TeamMode = Literal["peer", "client"]


@dataclass(frozen=True)
class TeamConfig:
    """A team building one map at once over Eclipse Zenoh (issue 15): off unless ``enabled``.

    Endpoints are Zenoh locators (``tcp/HOST:PORT``), several separated by commas. With the team
    on and nothing else said, the robot listens on loopback only and scouts nobody.
    """

    enabled: bool = spec(False, doc="share keyframes with the team (needs the team extra)")
    name: str = spec("team", doc="team name: the key space onboard/<name>/... (letters, digits, - and _)")
    robot: str = spec("", doc="this robot's id in the team ('' = robot.name); unique in the team")
    mode: TeamMode = spec("peer", doc="Zenoh mode: peer (peer-to-peer) or client (through a zenohd router)")
    listen: str = spec("tcp/127.0.0.1:7447", doc="Zenoh endpoints to listen on, comma-separated ('' = none)")
    connect: str = spec("", doc="Zenoh endpoints of peers or routers to connect to, comma-separated")
    multicast_scouting: bool = spec(False, doc="find peers by UDP multicast on the LAN (off: only connect)")
    zenoh_config: str = spec("", doc="a Zenoh JSON5 config file read first (TLS, access control); "
                                     "the keys above override it")
    ingest_per_job: int = spec(2, lo=1, hi=1000, doc="received keyframes inserted into the map per perception job")
    queue: int = spec(64, lo=1, hi=100000, doc="received keyframes waiting; beyond it they are dropped "
                                               "(counted) and come again with the next catch-up")
    catchup_s: float = spec(2.0, lo=0.05, hi=3600.0, doc="ask the team's queryables for missed keyframes this often")
    max_message_kb: int = spec(512, lo=16, hi=65536, doc="a received keyframe larger than this is dropped (counted)")

    def endpoints(self, which: Literal["listen", "connect"]) -> list[str]:
        """The listen or connect endpoints as a list."""
        return [e.strip() for e in getattr(self, which).split(",") if e.strip()]

    def check(self, prefix: str, name: str) -> None:
        """Names usable in Zenoh keys, endpoints that are Zenoh locators, a readable Zenoh config."""
        for key in ("name", "robot"):
            value = getattr(self, key)
            if (value or key == "name") and not re.fullmatch(r"[A-Za-z0-9_-]{1,64}", value):
                raise ConfigError(f"{name}: {prefix}{key}: {value!r} must be 1-64 letters, digits, '-' or '_' "
                                  f"(it is a part of the Zenoh key onboard/<team>/<robot>/...)")
        for which in ("listen", "connect"):
            for e in self.endpoints(which):  # type: ignore[arg-type]
                if not re.fullmatch(r"(tcp|udp|tls|quic|ws|unixsock-stream)/\S+", e):
                    raise ConfigError(f"{name}: {prefix}{which}: {e!r} is not a Zenoh endpoint "
                                      f"(e.g. tcp/127.0.0.1:7447 or tls/robot2.local:7447)")
        if self.mode == "client" and not self.endpoints("connect") and not self.multicast_scouting:
            raise ConfigError(f"{name}: {prefix}connect: a client needs a router to connect to "
                              f"(e.g. tcp/192.168.1.10:7447), or multicast_scouting: true")
        if self.zenoh_config and not Path(self.zenoh_config).is_file():
            raise ConfigError(f"{name}: {prefix}zenoh_config: {self.zenoh_config!r}: no such file")


@dataclass(frozen=True)
class Config:
    """A whole robot configuration."""

    robot: RobotConfig = section(RobotConfig)
    camera: CameraConfig = section(CameraConfig)
    pan: PanConfig = section(PanConfig)
    vision: VisionConfig = section(VisionConfig)
    control: ControlConfig = section(ControlConfig)
    map: MapConfig = section(MapConfig)
    sim: SimConfig = section(SimConfig)
    web: WebConfig = section(WebConfig)
    team: TeamConfig = section(TeamConfig)
    source: str = field(default="<defaults>", compare=False, metadata={"internal": True})


def load_config(path: str | Path | None = None, overrides: typing.Sequence[str] = ()) -> Config:
    """Load ``path`` (None = defaults), apply ``key=value`` overrides, validate, freeze."""
    name = str(path) if path is not None else "<defaults>"
    data: dict[str, Any] = {}
    if path is not None:
        try:
            raw = Path(path).read_bytes()
        except OSError as err:
            raise ConfigError(f"{name}: cannot read config file ({err.strerror})") from err
        try:
            text = raw.decode("utf-8")
        except UnicodeDecodeError as err:
            line = raw[:err.start].count(b"\n") + 1
            raise ConfigError(f"{name}: line {line}: byte 0x{raw[err.start]:02x} is not UTF-8 text: save the "
                              "config as UTF-8 (is it a YAML file?)") from None
        loaded = _parse_yaml(text, name)
        if loaded is None:
            raise ConfigError(f"{name}: the file is empty (no settings): give at least one section, e.g. "
                              "robot: (see configs/*.yaml)")
        if not isinstance(loaded, dict):
            raise ConfigError(f"{name}: the top level must be a mapping of sections, got {type(loaded).__name__}")
        data = loaded
    for item in overrides:
        _apply_override(data, item, name)
    cfg = _build(Config, data, "", name)
    return dataclasses.replace(cfg, source=name)


class _DuplicateKey(yaml.YAMLError):
    def __init__(self, key: Any, line: int, first_line: int) -> None:
        super().__init__(f"duplicate key {key!r}")
        self.key, self.line, self.first_line = key, line, first_line


class _UniqueKeyLoader(yaml.SafeLoader):
    """PyYAML's SafeLoader, but a key given twice in one mapping is an error (YAML says keys are
    unique; PyYAML silently keeps the last one, so a second ``robot:`` section would win)."""


def _construct_unique_mapping(loader: _UniqueKeyLoader, node: yaml.MappingNode) -> dict[Any, Any]:
    first: dict[Any, int] = {}
    for key_node, _ in node.value:
        if key_node.tag == "tag:yaml.org,2002:merge":  # '<<: *base' may be overridden by its own keys
            continue
        key = loader.construct_object(key_node, deep=True)
        with contextlib.suppress(TypeError):  # an unhashable key: construct_mapping says so itself
            line = key_node.start_mark.line + 1
            if key in first:
                raise _DuplicateKey(key, line, first[key])
            first[key] = line
    return loader.construct_mapping(node, deep=True)


_UniqueKeyLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _construct_unique_mapping)


def _parse_yaml(text: str, name: str) -> Any:
    """YAML text -> plain data, with duplicate keys refused (file and ``--set`` values alike)."""
    try:
        return yaml.load(text, Loader=_UniqueKeyLoader)  # a SafeLoader: no arbitrary objects
    except _DuplicateKey as err:
        raise ConfigError(f"{name}: line {err.line}: key {err.key!r} is given twice (first on line "
                          f"{err.first_line}); keep one") from None
    except yaml.YAMLError as err:
        raise ConfigError(f"{name}: not valid YAML: {err}") from err


def config_from_dict(data: dict[str, Any], source: str = "<dict>") -> Config:
    """Validate an in-memory mapping exactly like a file (used by simulations and tests)."""
    return dataclasses.replace(_build(Config, data, "", source), source=source)


def config_to_dict(cfg: Any) -> dict[str, Any]:
    """The resolved config as plain data (for ``config check`` and run logs)."""
    out: dict[str, Any] = {}
    for f in dataclasses.fields(cfg):
        if f.metadata.get("internal"):
            continue
        value = getattr(cfg, f.name)
        if dataclasses.is_dataclass(value):
            out[f.name] = config_to_dict(value)
        elif isinstance(value, tuple):
            out[f.name] = list(value)
        else:
            out[f.name] = value
    return out


def _apply_override(data: dict[str, Any], item: str, name: str) -> None:
    key, sep, raw = item.partition("=")
    if not sep or not key.strip():
        raise ConfigError(f"--set {item!r}: expected dotted.key=value")
    value = _parse_yaml(raw, f"--set {key}") if raw.strip() else ""
    parts = key.strip().split(".")
    node = data
    for part in parts[:-1]:
        child = node.setdefault(part, {})
        if not isinstance(child, dict):
            raise ConfigError(f"{name}: --set {key}: '{part}' is not a section")
        node = child
    node[parts[-1]] = value


def _build(cls: type[T], data: Any, prefix: str, name: str) -> T:
    where = prefix.rstrip(".") or "top level"
    if not isinstance(data, dict):
        raise ConfigError(f"{name}: {where}: expected a mapping, got {data!r}")
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if not f.metadata.get("internal")}  # type: ignore[arg-type]
    unknown = sorted(set(data) - set(fields))
    if unknown:
        raise ConfigError(f"{name}: unknown key '{prefix}{unknown[0]}' (known: {', '.join(sorted(fields))})")
    kwargs: dict[str, Any] = {}
    for key, value in data.items():
        f = fields[key]
        kwargs[key] = _coerce(hints[key], value, f, f"{prefix}{key}", name)
    built = cls(**kwargs)
    check = getattr(built, "check", None)
    if check is not None:  # a section's checks across its keys
        check(prefix, name)
    return built


def _coerce(tp: Any, value: Any, f: dataclasses.Field[Any], key: str, name: str) -> Any:
    if dataclasses.is_dataclass(tp):
        return _build(tp, value if value is not None else {}, key + ".", name)  # type: ignore[arg-type]
    origin = typing.get_origin(tp)
    if origin is Literal:
        choices = typing.get_args(tp)
        if value not in choices:
            raise ConfigError(f"{name}: {key}: {value!r} is not one of {', '.join(map(str, choices))}")
        return value
    if origin in (tuple, list):
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{name}: {key}: expected a list of numbers, got {value!r}")
        numbers = tuple(_number(float, v, f, f"{key}[{i}]", name) for i, v in enumerate(value))
        lengths = f.metadata.get("lengths")
        if lengths and len(numbers) not in lengths:
            raise ConfigError(f"{name}: {key}: {len(numbers)} values given; expected "
                              f"{', '.join(map(str, lengths[:-1]))} or {lengths[-1]} (the lengths OpenCV accepts)")
        return numbers
    if origin in (typing.Union, types.UnionType):
        raise TypeError(f"config field {key} uses an unsupported union type")
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{name}: {key}: expected true or false, got {value!r}")
        return value
    if tp is str:
        if isinstance(value, bool) or not isinstance(value, (str, int, float)):
            raise ConfigError(f"{name}: {key}: expected a string, got {value!r}")
        return str(value)
    if tp in (int, float):
        return _number(tp, value, f, key, name)
    raise TypeError(f"config field {key} has unsupported type {tp!r}")


def _number(tp: type, value: Any, f: dataclasses.Field[Any], key: str, name: str) -> Any:
    if tp is float and isinstance(value, str):  # YAML 1.1 reads "2e-3" as a string
        with contextlib.suppress(ValueError):
            value = float(value)
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(f"{name}: {key}: expected a number, got {value!r}")
    if tp is int:
        if isinstance(value, float) and not value.is_integer():
            raise ConfigError(f"{name}: {key}: expected a whole number, got {value!r}")
        value = int(value)
    else:
        value = float(value)
        if not math.isfinite(value):
            raise ConfigError(f"{name}: {key}: {value!r} is not a finite number")
    lo, hi = f.metadata.get("lo"), f.metadata.get("hi")
    if (lo is not None and value < lo) or (hi is not None and value > hi):
        raise ConfigError(f"{name}: {key}: {value!r} is out of range [{lo}, {hi}]")
    return value
