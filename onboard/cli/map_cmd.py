"""``onboard map ...``: build, inspect, localize in, plan in, draw and merge appearance maps."""

from __future__ import annotations

import argparse
import json
import math
import time
from collections import Counter
from pathlib import Path
from typing import Any

import cv2
import networkx as nx
import numpy as np
from numpy.typing import NDArray

from onboard.cli.args import config_overrides, picture_path
from onboard.cli.frames import camera_image
from onboard.cli.map_draw import THUMB_MAX, draw_graph
from onboard.cli.output import emit_json, progress, table
from onboard.config import Config, load_config
from onboard.errors import InputFileError, MapFileError
from onboard.vision.camera import CameraModel
from onboard.vision.features import read_image
from onboard.vision.graph import AppearanceGraph
from onboard.vision.localize import LocalizeResult
from onboard.vision.mapping import Mapper
from onboard.vision.mapstore import MapStore, camera_from_dict, camera_to_dict
from onboard.vision.merge import merge_maps
from onboard.vision.planning import plan_views

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".pgm", ".ppm", ".tif", ".tiff")
#: isolated vertex ids listed by map build/info (all are counted)
ISOLATED_LISTED = 100


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser("map", help="appearance maps: build, info, localize, plan, draw, merge")
    msub = p.add_subparsers(dest="map_command", metavar="ACTION", required=True)

    b = msub.add_parser("build", help="feed images in order through localize-or-insert (like the robot)")
    b.add_argument("inputs", nargs="+", metavar="IMAGES_OR_DIR", help="images in driving order, or folders of them")
    b.add_argument("--config", required=True, help="robot config: camera, robot name, vision and map settings")
    b.add_argument("--out", required=True, metavar="MAP", help="map file (created, or extended if it exists)")
    _common(b)
    b.set_defaults(handler=_build)

    i = msub.add_parser("info", help="counts, robots, cameras, schema, integrity")
    i.add_argument("map", help="map file (.sqlite)")
    i.add_argument("--json", action="store_true", help="print one JSON document")
    i.set_defaults(handler=_info)

    lo = msub.add_parser("localize", help="localize images in the map (never changes it)")
    lo.add_argument("map", help="map file (.sqlite)")
    lo.add_argument("images", nargs="+", metavar="IMAGE", help="images to localize")
    lo.add_argument("--config", help="camera of the images (default: the map's creating camera)")
    _common(lo)
    lo.set_defaults(handler=_localize)

    pl = msub.add_parser("plan", help="Dijkstra (cost 1/inliers) from one view to a goal view")
    pl.add_argument("map", help="map file (.sqlite)")
    pl.add_argument("--from", dest="start", required=True, metavar="IMAGE", help="a view of where the robot is")
    pl.add_argument("--to", dest="goal", required=True, metavar="IMAGE", help="a view of the goal")
    pl.add_argument("--config", help="camera of the images (default: the map's creating camera)")
    pl.add_argument("--insert-goal", action="store_true",
                    help="insert the goal image when it is not in the map (paper IV-C); changes the map")
    _common(pl)
    pl.set_defaults(handler=_plan)

    d = msub.add_parser("draw", help="draw the graph with thumbnails and edge weights")
    d.add_argument("map", help="map file (.sqlite)")
    d.add_argument("-o", "--out", required=True, type=picture_path, metavar="OUT.png",
                   help="picture to write (.png or .jpg)")
    d.set_defaults(handler=_draw)

    m = msub.add_parser("merge", help="merge map B into map A (linked by localization) as a new map")
    m.add_argument("map_a", metavar="A", help="first map file")
    m.add_argument("map_b", metavar="B", help="second map file")
    m.add_argument("-o", "--out", required=True, metavar="C", help="merged map file to write (A and B are kept)")
    m.add_argument("--config", help="vision and map settings for the linking (default: defaults)")
    _common(m)
    m.set_defaults(handler=_merge)


def _common(p: argparse.ArgumentParser) -> None:
    config_overrides(p)
    p.add_argument("--json", action="store_true", help="print one JSON document")


# inputs ---------------------------------------------------------------------------------------


def image_paths(inputs: list[str]) -> list[Path]:
    """Files as given, directories expanded to their image files sorted by name."""
    out: list[Path] = []
    for raw in inputs:
        p = Path(raw)
        if p.is_dir():
            files = sorted(f for f in p.iterdir() if f.suffix.lower() in IMAGE_SUFFIXES and f.is_file())
            if not files:
                raise InputFileError(f"{p}: directory holds no images ({', '.join(IMAGE_SUFFIXES)})")
            out.extend(files)
        elif p.is_file():
            out.append(p)
        else:
            raise InputFileError(f"{p}: no such image file or directory")
    return out


def image_file(path: str | Path) -> Path:
    """An image path that names a file (a directory or a missing path is an InputFileError)."""
    p = Path(path)
    if p.is_dir():
        raise InputFileError(f"{p}: is a directory, not an image file")
    if not p.is_file():
        raise InputFileError(f"{p}: no such image file")
    return p


def load_frame(path: Path, camera: CameraModel, camera_source: str) -> NDArray[np.uint8]:
    """Read an image taken by ``camera`` (see :func:`onboard.cli.frames.camera_image`)."""
    return camera_image(path, read_image(image_file(path)), camera, camera_source)


def _open_config(args: argparse.Namespace, store: MapStore) -> tuple[Config, CameraModel, str]:
    """The config, the camera of the images and where that camera comes from (for messages)."""
    cfg = load_config(args.config, args.overrides)
    if args.config is None:
        return cfg, camera_from_dict(store.meta["camera"]), f"the camera that made {store.path} (or give --config)"
    return cfg, CameraModel.from_config(cfg.camera), f"{args.config}: camera"


def _open_readonly(path: str, args: argparse.Namespace) -> tuple[Mapper, Config, CameraModel, str]:
    store = MapStore.open(path, readonly=True)
    try:
        cfg, cam, where = _open_config(args, store)
        return Mapper(store, cam, cfg.vision, cfg.robot.name, cfg.map), cfg, cam, where
    except BaseException:
        store.close()
        raise


# commands -------------------------------------------------------------------------------------


def _build(args: argparse.Namespace) -> int:
    cfg = load_config(args.config, args.overrides)
    camera = CameraModel.from_config(cfg.camera)
    paths = image_paths(args.inputs)
    out = Path(args.out)
    new = not out.exists()
    t0 = time.perf_counter()
    try:
        with Mapper.open(out, cfg) as mapper:
            for n, path in enumerate(paths, 1):
                res = mapper.process(load_frame(path, camera, f"{args.config}: camera"), path.name)
                what = f"new vertex {res.vertex}" if res.inserted else f"at vertex {res.vertex}"
                progress(f"[{n}/{len(paths)}] {path.name}: {res.status}, {what}, {res.inliers} inliers, "
                         f"{mapper.n_vertices} vertices {mapper.n_features} features")
            doc: dict[str, Any] = {
                "vertices": mapper.n_vertices, "features": mapper.n_features, "edges": mapper.n_edges,
                "seconds": round(time.perf_counter() - t0, 3), "connectivity": connectivity(mapper.graph)}
    except BaseException:
        if new:
            _remove_if_empty(out)
        raise
    if args.json:
        emit_json(doc)
    else:
        print(f"{args.out}: {doc['vertices']} vertices, {doc['features']} features, {doc['edges']} edges "
              f"in {doc['seconds']:.2f} s")
        _connectivity_table(doc["connectivity"])
    return 0


def _remove_if_empty(path: Path) -> None:
    """A map this command created and could not fill is not left behind (one with keyframes is kept)."""
    try:
        with MapStore.open(path, readonly=True, check=False) as store:
            if store.counts()["vertices"]:
                return
    except MapFileError:
        pass
    for f in (path, Path(f"{path}-wal"), Path(f"{path}-shm")):
        f.unlink(missing_ok=True)


def connectivity(graph: AppearanceGraph) -> dict[str, Any]:
    """Connected components and isolated vertices (no edge: navigation can never reach or leave them)."""
    sizes = sorted((len(c) for c in nx.connected_components(graph.g)), reverse=True)
    isolated = sorted(int(v) for v, degree in graph.g.degree() if degree == 0)
    return {"components": len(sizes), "largest_component": sizes[0] if sizes else 0,
            "isolated_vertices": len(isolated), "isolated": isolated[:ISOLATED_LISTED]}


def _connectivity_table(c: dict[str, Any]) -> None:
    listed = ", ".join(map(str, c["isolated"])) + (" ..." if c["isolated_vertices"] > len(c["isolated"]) else "")
    table([("components", c["components"]), ("largest component (vertices)", c["largest_component"]),
           ("isolated vertices", f"{c['isolated_vertices']}" + (f": {listed}" if listed else ""))],
          ["connectivity", "value"])


def _info(args: argparse.Namespace) -> int:
    with MapStore.open(args.map, readonly=True) as store:
        counts = store.counts()
        vertices = store.vertex_records()
        graph = AppearanceGraph()
        for v in vertices:
            graph.add_vertex(v.id, v.source)
        graph.add_edges(store.edges())
        meta = store.meta
    robots = Counter(v.robot for v in vertices)
    cameras = Counter(json.dumps(camera_to_dict(v.camera)) for v in vertices)
    doc = {"file": args.map, "bytes": Path(args.map).stat().st_size, "schema_version": meta["schema_version"],
           "integrity": "ok", **counts,
           "robots": [{"robot": r, "vertices": n} for r, n in robots.most_common()],
           "cameras": [{**json.loads(c), "vertices": n} for c, n in cameras.most_common()],
           "connectivity": connectivity(graph),
           "created_by": meta["robot"], "created": meta["created"], "settings": meta["settings"]}
    if args.json:
        emit_json(doc)
        return 0
    print(f"{args.map}: schema {doc['schema_version']}, integrity ok, {doc['bytes']} bytes")
    table([(k, counts[k]) for k in ("vertices", "features", "appearances", "edges")], ["table", "rows"])
    table([(r["robot"], r["vertices"]) for r in doc["robots"]], ["robot", "vertices"])
    table([(f"{c['fx']:.1f},{c['fy']:.1f},{c['cx']:.1f},{c['cy']:.1f}", f"{c['width']}x{c['height']}",
            f"{math.degrees(c['tilt_rad']):.1f}", c["height_m"], c["vertices"]) for c in doc["cameras"]],
          ["fx,fy,cx,cy", "size", "tilt_deg", "height_m", "vertices"])
    _connectivity_table(doc["connectivity"])
    return 0


def _result_doc(name: str, res: LocalizeResult, mapper: Mapper) -> dict[str, Any]:
    return {"image": name, "vertex": res.vertex,
            "source": mapper.vertex(res.vertex).source if res.vertex is not None else None,
            "votes": res.votes, "inliers": res.inliers, "status": res.status}


def _localize(args: argparse.Namespace) -> int:
    paths = [image_file(p) for p in args.images]
    mapper, _, cam, where = _open_readonly(args.map, args)
    with mapper:
        docs = [_result_doc(str(p), mapper.localize(load_frame(p, cam, where)), mapper) for p in paths]
    if args.json:
        emit_json(docs)
    else:
        table([(d["image"], d["status"], d["vertex"], d["source"], d["votes"], d["inliers"]) for d in docs],
              ["image", "status", "vertex", "source", "votes", "inliers"])
    return 0


def _plan(args: argparse.Namespace) -> int:
    start, goal = image_file(args.start), image_file(args.goal)
    if args.insert_goal:
        store = MapStore.open(args.map)
        try:
            cfg, cam, where = _open_config(args, store)
            mapper = Mapper(store, cam, cfg.vision, cfg.robot.name, cfg.map)
        except BaseException:
            store.close()
            raise
    else:
        mapper, cfg, cam, where = _open_readonly(args.map, args)
    with mapper:
        route = plan_views(mapper, load_frame(start, cam, where), load_frame(goal, cam, where),
                           insert_goal=args.insert_goal, goal_source=Path(args.goal).name,
                           min_weight=cfg.control.plan_min_inliers)
        sources = [mapper.vertex(v).source for v in route.plan.path]
    doc = {"path": route.plan.path, "sources": sources, "cost": route.plan.cost}
    if args.json:
        emit_json(doc)
    else:
        table([(i, v, s) for i, (v, s) in enumerate(zip(route.plan.path, sources, strict=True))],
              ["step", "vertex", "source"])
        print(f"cost {route.plan.cost:.4g} (sum of 1/inliers)")
    return 0


def _merge(args: argparse.Namespace) -> int:
    cfg = load_config(args.config, args.overrides)
    for p in (args.map_a, args.map_b):
        if not Path(p).is_file():
            raise MapFileError(f"{p}: no such map file")
    res = merge_maps(args.map_a, args.map_b, args.out, cfg.vision, cfg.map,
                     progress=lambda i, n: progress(f"[{i}/{n}] vertices of {args.map_b} inserted"))
    doc = {"vertices": res.vertices, "features": res.features, "edges": res.edges, "cross_edges": res.cross_edges}
    if args.json:
        emit_json(doc)
    else:
        print(f"{args.out}: {res.vertices} vertices, {res.features} features, {res.edges} edges "
              f"({res.cross_edges} join the two maps)")
    return 0


# drawing --------------------------------------------------------------------------------------


def _draw(args: argparse.Namespace) -> int:
    out = Path(args.out)
    with MapStore.open(args.map, readonly=True) as store:
        vertices = store.vertex_records()
        edges = store.edges()
        thumbs = {v.id: store.thumbnail(v.id) for v in vertices} if len(vertices) <= THUMB_MAX else {}
    drawing = draw_graph(vertices, edges, thumbs)
    if not cv2.imwrite(str(out), drawing.image):
        raise InputFileError(f"{out}: cannot write the picture (check the directory and the .png suffix)")
    print(f"{out}: {len(vertices)} vertices, {len(edges)} edges")
    return 0
