"""The web view's server: aiohttp in its own thread, WebSocket for the live parts.

* ``GET /``: the page (``static/index.html``, no build step, no external assets).
* ``GET /api/state``: the latest tick (mode, status, servo stage and errors, odometry), the
  trajectory, this run's keyframes and the planned path, as JSON.
* ``GET /api/frame.jpg``: the frame the latest tick used, with its features marked (encoded
  here, in the server's thread, at most once per tick: the loop only hands over a reference).
* ``GET /api/map`` and ``/api/thumb/{vertex}``: the map file's vertices, edges and thumbnails
  (a read-only SQLite connection of the server's own; WAL lets it read while the loop writes).
* ``/ws``: the server pushes the state at up to ``PUSH_HZ``; the page sends ``drive``/``stop``
  (teleop, with the deadman of :class:`~onboard.web.teleop.WebTeleop`) and ``goal``.

Security: the server binds 127.0.0.1 unless told otherwise (reach it through an SSH tunnel,
``systemd/README.md``). On any other address a token is needed to drive (the config's
``web.token``, or a random one printed at start); a page without it sees the status read-only.
"""

from __future__ import annotations

import asyncio
import contextlib
import hmac
import ipaddress
import json
import logging
import secrets
import threading
from collections.abc import Callable
from dataclasses import asdict
from importlib import resources
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from onboard.errors import ConfigError, DriverUnavailable, MapError
from onboard.telemetry import Snapshot, Telemetry
from onboard.web.teleop import WebTeleop

log = logging.getLogger(__name__)

PUSH_HZ = 10.0
JPEG_QUALITY = 80
#: how the frame marks (BGR colour, radius px, thickness; -1 = filled) all features, those matched
#: to the vertex or waypoint, and the geometry's inliers; the page's legend names the same colours
MARKS = (((0, 215, 255), 2, 1), ((40, 40, 230), 3, 1), ((60, 200, 40), 3, -1))


def _count(points: Any) -> int:
    return 0 if points is None else len(points)


def parse_listen(text: str) -> tuple[str, int]:
    """``[HOST:]PORT`` (host default 127.0.0.1); port 0 picks a free one."""
    host, _, port = text.rpartition(":")
    host = host.strip("[]") or "127.0.0.1"
    try:
        number = int(port)
    except ValueError as err:
        raise ConfigError(f"web listen address {text!r}: expected [HOST:]PORT, e.g. 8080 or 0.0.0.0:8080") from err
    if not 0 <= number <= 65535:
        raise ConfigError(f"web listen address {text!r}: port {number} is not in 0..65535")
    return host, number


def is_loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def _load_aiohttp() -> Any:
    try:
        from aiohttp import web
    except ImportError as err:
        raise DriverUnavailable(f"the web view needs aiohttp ({err}): install the 'web' extra, e.g. "
                                "python3 -m pip --python .venv/bin/python install -e '.[web]'") from err
    return web


class WebView:
    """The live page for one run (or, with no telemetry, for one map file: ``onboard view``)."""

    def __init__(self, listen: str, *, telemetry: Telemetry | None = None, teleop: WebTeleop | None = None,
                 map_path: Path | None = None, token: str = "", info: dict[str, Any] | None = None,
                 on_goal: Callable[[int], str] | None = None) -> None:
        self.host, self.port = parse_listen(listen)
        self.telemetry, self.teleop, self.map_path = telemetry, teleop, map_path
        self.info = dict(info or {})
        self.on_goal = on_goal
        #: the token that lets a page drive; '' on loopback without one configured (anyone local may)
        self.token = token or ("" if is_loopback(self.host) else secrets.token_urlsafe(12))
        self._web = _load_aiohttp()
        self._loop: asyncio.AbstractEventLoop | None = None
        self._runner: Any = None
        self._thread: threading.Thread | None = None
        self._ready = threading.Event()
        self._error: BaseException | None = None
        self._frame_cache: tuple[int, bytes] | None = None
        self._store: Any = None
        self.clients = 0

    # life cycle ---------------------------------------------------------------------------------

    @property
    def url(self) -> str:
        host = self.host if ":" not in self.host else f"[{self.host}]"
        query = f"/?token={self.token}" if self.token else "/"
        return f"http://{host}:{self.port}{query}"

    def start(self) -> WebView:
        """Serve from a daemon thread; returns once the socket listens (or raises why it cannot)."""
        self._thread = threading.Thread(target=self._serve, name="onboard-web", daemon=True)
        self._thread.start()
        self._ready.wait(10.0)
        if self._error is not None:
            raise ConfigError(f"web view on {self.host}:{self.port}: {self._error}") from self._error
        if not self._ready.is_set():
            raise ConfigError(f"web view on {self.host}:{self.port}: did not start within 10 s")
        return self

    def close(self) -> None:
        """Stop serving (the robot is stopped by the teleop deadman as the pages disconnect); safe twice."""
        if self.teleop is not None:
            self.teleop.stop()
        loop, thread = self._loop, self._thread
        if loop is not None and thread is not None and thread.is_alive():
            asyncio.run_coroutine_threadsafe(self._shutdown(), loop).result(timeout=10.0)
            thread.join(timeout=10.0)
        self._thread = None

    def __enter__(self) -> WebView:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _serve(self) -> None:
        loop = asyncio.new_event_loop()
        self._loop = loop
        try:
            loop.run_until_complete(self._startup())
        except BaseException as err:  # the bind failed: hand it to start()
            self._error = err
            self._ready.set()
            loop.close()
            return
        self._ready.set()
        loop.run_forever()
        loop.close()

    async def _startup(self) -> None:
        web = self._web
        app = web.Application()
        app.add_routes([web.get("/", self._page), web.get("/api/state", self._state),
                        web.get("/api/frame.jpg", self._frame), web.get("/api/map", self._map),
                        web.get("/api/thumb/{vertex}", self._thumb), web.get("/ws", self._ws)])
        self._runner = web.AppRunner(app, access_log=None)
        await self._runner.setup()
        site = web.TCPSite(self._runner, self.host, self.port)
        await site.start()
        sockets = site._server.sockets if site._server is not None else []  # the port the OS chose for 0
        if sockets:
            self.port = int(sockets[0].getsockname()[1])

    async def _shutdown(self) -> None:
        if self._runner is not None:
            await self._runner.cleanup()
        if self._store is not None:
            self._store.close()
            self._store = None
        assert self._loop is not None
        self._loop.call_soon(self._loop.stop)

    # requests -----------------------------------------------------------------------------------

    def may_drive(self, request: Any) -> bool:
        """A page may drive when this run takes web teleop and it shows the token (if one is set)."""
        if self.teleop is None:
            return False
        if not self.token:
            return True
        return hmac.compare_digest(str(request.query.get("token", "")), self.token)

    async def _page(self, request: Any) -> Any:
        html = resources.files("onboard.web").joinpath("static/index.html").read_text(encoding="utf-8")
        return self._web.Response(text=html, content_type="text/html", headers={"Cache-Control": "no-store"})

    def state(self, control: bool) -> dict[str, Any]:
        """The JSON the page draws from (also pushed over the WebSocket)."""
        doc: dict[str, Any] = {"info": self.info, "control": control, "teleop": self.teleop is not None,
                               "live": self.telemetry is not None}
        if self.telemetry is None:
            return doc
        snap = self.telemetry.latest()
        if snap is not None:
            doc.update(seq=snap.seq, t=round(snap.t - self.telemetry.started, 3), mode=snap.mode,
                       status=snap.status,
                       record=asdict(snap.record), path=list(snap.path),
                       features=_count(snap.keypoints), matched=_count(snap.matched), inliers=_count(snap.inliers))
        doc["goal_answer"] = self.telemetry.goal_answer
        doc["trajectory"] = [[round(x, 3), round(y, 3)] for x, y in self.telemetry.trajectory()]
        doc["keyframes"] = [[v, round(x, 3), round(y, 3)] for v, x, y in self.telemetry.keyframes()]
        return doc

    async def _state(self, request: Any) -> Any:
        return self._web.json_response(self.state(self.may_drive(request)))

    async def _frame(self, request: Any) -> Any:
        snap = self.telemetry.latest() if self.telemetry is not None else None
        if snap is None or snap.image is None:
            raise self._web.HTTPNotFound(text="no frame yet")
        return self._web.Response(body=self._jpeg(snap), content_type="image/jpeg",
                                  headers={"Cache-Control": "no-store", "X-Frame-Seq": str(snap.seq)})

    def _jpeg(self, snap: Snapshot) -> bytes:
        if self._frame_cache is not None and self._frame_cache[0] == snap.seq:
            return self._frame_cache[1]
        assert snap.image is not None
        img = snap.image if snap.image.ndim == 3 else cv2.cvtColor(snap.image, cv2.COLOR_GRAY2BGR)
        img = img.copy()
        layers = (snap.keypoints, snap.matched, snap.inliers)
        for points, (colour, radius, thickness) in zip(layers, MARKS, strict=True):
            if points is not None:
                for x, y in np.rint(np.asarray(points)[:, :2]).astype(int):
                    cv2.circle(img, (int(x), int(y)), radius, colour, thickness, cv2.LINE_AA)
        ok, buf = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY])
        data = bytes(buf) if ok else b""
        self._frame_cache = (snap.seq, data)
        return data

    def _map_store(self) -> Any:
        if self.map_path is None or not self.map_path.is_file():
            return None
        if self._store is None:
            from onboard.vision.mapstore import MapStore

            self._store = MapStore.open(self.map_path, readonly=True, check=False)
        return self._store

    async def _map(self, request: Any) -> Any:
        try:
            store = self._map_store()
            vertices, edges = store.graph_listing() if store is not None else ([], [])
        except MapError as err:
            raise self._web.HTTPServiceUnavailable(text=str(err)) from err
        return self._web.json_response({
            "file": str(self.map_path) if self.map_path else None,
            "vertices": [{"id": i, "source": s, "robot": r} for i, s, r in vertices],
            "edges": [[a, b, w] for a, b, w in edges]})

    async def _thumb(self, request: Any) -> Any:
        try:
            vertex = int(request.match_info["vertex"])
            store = self._map_store()
            data = store.thumbnail(vertex) if store is not None else None
        except (ValueError, MapError) as err:
            raise self._web.HTTPNotFound(text=str(err)) from err
        if not data:
            raise self._web.HTTPNotFound(text=f"vertex {vertex} has no thumbnail")
        kind = "image/png" if data[:4] == b"\x89PNG" else "image/jpeg"
        return self._web.Response(body=data, content_type=kind, headers={"Cache-Control": "max-age=3600"})

    async def _ws(self, request: Any) -> Any:
        web = self._web
        ws = web.WebSocketResponse(heartbeat=5.0)
        await ws.prepare(request)
        control = self.may_drive(request)
        self.clients += 1
        pusher = asyncio.ensure_future(self._push(ws, control))
        try:
            async for msg in ws:
                if msg.type != web.WSMsgType.TEXT:
                    continue
                reply = self._command(msg.data, control)
                if reply is not None:
                    await ws.send_json(reply)
        finally:
            pusher.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await pusher
            self.clients -= 1
            if control and self.teleop is not None:
                self.teleop.stop()  # the page went away: the deadman, at once
        return ws

    async def _push(self, ws: Any, control: bool) -> None:
        last = -1
        while not ws.closed:
            snap = self.telemetry.latest() if self.telemetry is not None else None
            seq = snap.seq if snap is not None else 0
            if seq != last:
                last = seq
                await ws.send_json({"type": "state", **self.state(control)})
            await asyncio.sleep(1.0 / PUSH_HZ)

    def _command(self, text: str, control: bool) -> dict[str, Any] | None:
        """One message from the page; a page that may not drive is told so, and nothing moves."""
        try:
            msg = json.loads(text)
            kind = msg.get("type") if isinstance(msg, dict) else None
        except json.JSONDecodeError:
            return {"type": "error", "error": "not JSON"}
        # driving needs the right to; choosing a goal too while a robot runs (a map file's view just answers)
        if (kind in ("drive", "stop") or (kind == "goal" and self.telemetry is not None)) and not control:
            return {"type": "error", "error": "read-only: open the page with the token printed at start to drive"}
        if kind == "drive" and self.teleop is not None:
            try:
                self.teleop.drive(float(msg.get("v", 0.0)), float(msg.get("w", 0.0)))
            except (TypeError, ValueError):
                self.teleop.stop()
            return None
        if kind == "stop" and self.teleop is not None:
            self.teleop.stop()
            return None
        if kind == "goal" and self.on_goal is not None:
            try:
                return {"type": "goal", "message": self.on_goal(int(msg.get("vertex")))}
            except (TypeError, ValueError):
                return {"type": "error", "error": "goal: expected a vertex number"}
        return {"type": "error", "error": f"unknown message type {kind!r}"}
