"""The robot's Zenoh session: publish its keyframes, receive the team's, answer catch-up (issue 15).

Keys (``<team>`` and ``<robot>`` from the ``team`` config section)::

    onboard/<team>/<robot>/vertex/<id>   a keyframe of <robot>'s (its vertex <id>), :mod:`.codec`
    onboard/<team>/<robot>/alive         <robot>'s liveliness token: it is on the team
    onboard/<team>/<robot>/status        <robot>'s queryable: its counts as JSON (``team status``)

Nothing here blocks the control loop or writes the map. Zenoh's own threads only copy a
received message into a bounded inbox (:meth:`TeamLink.take` hands them to the map's writer,
the perception job: :mod:`onboard.team.ingest`); a message over the size bound or arriving at a
full inbox is counted and dropped. One thread of this module does the rest: it encodes and
puts the vertices the robot inserted (read back through its own read-only connection,
:mod:`onboard.team.archive`), answers the queries of the others, and every ``catchup_s`` (and
when a member joins) asks the team's queryables for the keyframes this map lacks, at most as
many as the inbox has room for. So a robot that joins late or restarts gets what it missed
from any peer that holds it, without a router; what a full inbox dropped comes with the next
catch-up.
"""

from __future__ import annotations

import collections
import dataclasses
import json
import logging
import re
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from onboard.config import TeamConfig
from onboard.errors import ConfigError, TeamUnavailable
from onboard.extras import install_command
from onboard.team.archive import Archive
from onboard.team.codec import FLAG_CATCHUP

log = logging.getLogger(__name__)

#: a catch-up query's payload (the ids this map holds, as ranges) is at most this long
MAX_QUERY_BYTES = 262_144
#: keyframes one query is answered with, at most
MAX_REPLIES = 256
#: how long a catch-up query waits for its replies (s)
QUERY_TIMEOUT_S = 5.0
#: a catch-up answer leaves out the vertices inserted this recently (s): they travel live
LIVE_GRACE_S = 1.0
#: the link thread's idle wake-up (s)
IDLE_S = 0.02


def team_robot(cfg_team: TeamConfig, robot_name: str) -> str:
    """This robot's team id: ``team.robot``, else ``robot.name`` (checked usable in a key)."""
    robot = cfg_team.robot or robot_name
    if not re.fullmatch(r"[A-Za-z0-9_-]{1,64}", robot):
        raise ConfigError(f"team.robot is empty and robot.name {robot!r} cannot be a team id (1-64 letters, "
                          f"digits, '-' or '_'): set team.robot")
    return robot


def zenoh_config(cfg: TeamConfig, *, listen: list[str] | None = None, connect: list[str] | None = None) -> Any:
    """The Zenoh session config of ``cfg`` (its ``zenoh_config`` file first, then our keys)."""
    zenoh = import_zenoh()
    try:
        conf = zenoh.Config.from_file(cfg.zenoh_config) if cfg.zenoh_config else zenoh.Config()
    except Exception as err:  # zenoh raises ZError (an Exception) on a bad file
        raise ConfigError(f"team.zenoh_config: {cfg.zenoh_config}: not a Zenoh config ({err})") from None
    conf.insert_json5("mode", json.dumps(cfg.mode))
    conf.insert_json5("listen/endpoints", json.dumps(cfg.endpoints("listen") if listen is None else listen))
    conf.insert_json5("connect/endpoints", json.dumps(cfg.endpoints("connect") if connect is None else connect))
    conf.insert_json5("scouting/multicast/enabled", json.dumps(cfg.multicast_scouting))
    return conf


def import_zenoh() -> Any:
    """The zenoh module, or TeamUnavailable saying how to install the team extra."""
    try:
        import zenoh
    except ImportError:
        raise TeamUnavailable(f"the team needs Eclipse Zenoh (the team extra): {install_command('team')}") from None
    return zenoh


def open_session(conf: Any) -> Any:
    zenoh = import_zenoh()
    try:
        return zenoh.open(conf)
    except Exception as err:  # ZError: e.g. the listen port is taken
        raise TeamUnavailable(f"cannot open the team's Zenoh session: {err} (check team.listen and "
                              f"team.connect)") from None


def vertex_key(team: str, robot: str, vertex: int | str) -> str:
    return f"onboard/{team}/{robot}/vertex/{vertex}"


@dataclass
class TeamStats:
    """What the link and the ingest counted (message sizes and latencies as lists, for stats)."""

    published: int = 0
    published_bytes: list[int] = field(default_factory=list)
    received: int = 0
    oversized: int = 0
    queue_full: int = 0
    malformed: int = 0
    duplicates: int = 0
    inserted: int = 0
    caught_up: int = 0
    answered: int = 0
    #: publish -> inserted into this map, seconds (live messages; both clocks are wall clocks)
    latency_s: list[float] = field(default_factory=list)
    #: publish -> arrived in the inbox, seconds (the network's share of latency_s)
    arrival_s: list[float] = field(default_factory=list)

    def counts(self) -> dict[str, int]:
        return {k: v for k, v in vars(self).items() if isinstance(v, int)}


class TeamLink:
    """One robot's session on the team; ``close()`` leaves the team (also on errors)."""

    def __init__(self, cfg: TeamConfig, robot: str, map_path: Path, meta: dict[str, Any]) -> None:
        self.cfg, self.robot, self.team = cfg, robot, cfg.name
        self.max_bytes = cfg.max_message_kb * 1024
        self.stats = TeamStats()
        self._lock = threading.Lock()
        #: message, arrival time (Unix), origin named by its key
        self._inbox: collections.deque[tuple[bytes, float, tuple[str, int]]] = collections.deque()
        self._waiting_ids: set[tuple[str, int]] = set()  # the origins in the inbox (catch-up skips them)
        self._outbox: collections.deque[int] = collections.deque()
        self._wake = threading.Event()
        self._closed = False
        self._members: dict[str, bool] = {}
        self._joined = threading.Event()
        #: what the robot is doing, for the others' ``team status`` (e.g. mapping, settled)
        self.phase = "mapping"
        self.session = open_session(zenoh_config(cfg))
        self._block = import_zenoh().CongestionControl.BLOCK
        try:
            self._archive = Archive(map_path, meta, robot)
        except BaseException:
            self.session.close()
            raise
        try:
            prefix = f"onboard/{self.team}"
            self._subscriber = self.session.declare_subscriber(f"{prefix}/*/vertex/*", self._on_sample)
            self._queries = self.session.declare_queryable(f"{prefix}/*/vertex/*")
            self._status_queries = self.session.declare_queryable(f"{prefix}/{robot}/status")
            self._token = self.session.liveliness().declare_token(f"{prefix}/{robot}/alive")
            self._alive = self.session.liveliness().declare_subscriber(f"{prefix}/*/alive", self._on_member,
                                                                       history=True)
        except BaseException:
            self.session.close()
            self._archive.close()
            raise
        self._thread = threading.Thread(target=self._run, name="onboard-team", daemon=True)
        self._thread.start()

    # the map's writer's side ----------------------------------------------------------------

    def publish(self, vertex: int) -> None:
        """Publish this robot's new vertex (encoded and put by the link thread)."""
        with self._lock:
            self._outbox.append(vertex)
        self._wake.set()

    def take(self, n: int) -> list[tuple[bytes, float, tuple[str, int]]]:
        """Up to ``n`` received messages, oldest first: bytes, arrival time (Unix time) and the
        origin (robot, vertex id) their key names (id -1 when the key's id is not a number)."""
        with self._lock:
            out = [self._inbox.popleft() for _ in range(min(n, len(self._inbox)))]
            self._waiting_ids.clear()
            self._waiting_ids.update(origin for *_, origin in self._inbox)
        return out

    def count(self, what: str, n: int = 1) -> None:
        with self._lock:
            setattr(self.stats, what, getattr(self.stats, what) + n)

    def note_latency(self, inserted_s: float, arrived_s: float) -> None:
        with self._lock:
            self.stats.latency_s.append(inserted_s)
            self.stats.arrival_s.append(arrived_s)

    def members(self) -> list[str]:
        """The robots whose liveliness token is alive (this one included)."""
        with self._lock:
            return sorted(r for r, alive in self._members.items() if alive)

    def snapshot(self) -> TeamStats:
        with self._lock:
            return dataclasses.replace(self.stats, published_bytes=list(self.stats.published_bytes),
                                       latency_s=list(self.stats.latency_s), arrival_s=list(self.stats.arrival_s))

    @property
    def waiting(self) -> int:
        with self._lock:
            return len(self._inbox) + len(self._outbox)

    def close(self) -> None:
        """Leave the team: stop the thread, undeclare everything, close the session."""
        if self._closed:
            return
        self._closed = True
        self._wake.set()
        self._thread.join(QUERY_TIMEOUT_S + 1.0)
        try:
            self.session.close()  # undeclares the token: the others see this robot leave
        finally:
            self._archive.close()

    def __enter__(self) -> TeamLink:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # Zenoh's threads: copy and count, nothing else ---------------------------------------------

    def _on_sample(self, sample: Any) -> None:
        parts = str(sample.key_expr).split("/")
        if len(parts) != 5 or parts[2] == self.robot:
            return  # our own keyframe (echoed, or served back by a mate)
        origin = (parts[2], int(parts[4])) if parts[4].isdigit() and len(parts[4]) < 10 else (parts[2], -1)
        size = len(sample.payload)
        with self._lock:
            self.stats.received += 1
            if size > self.max_bytes:
                self.stats.oversized += 1
                return
            if len(self._inbox) >= self.cfg.queue:
                self.stats.queue_full += 1
                return
        data = sample.payload.to_bytes()
        with self._lock:
            self._inbox.append((data, time.time(), origin))
            self._waiting_ids.add(origin)

    def _on_reply(self, reply: Any) -> None:
        if reply.ok is not None:
            self._on_sample(reply.ok)

    def _on_member(self, sample: Any) -> None:
        robot = str(sample.key_expr).split("/")[2]
        alive = str(sample.kind).endswith("PUT")
        with self._lock:
            joined = alive and not self._members.get(robot, False)
            self._members[robot] = alive
        if joined and robot != self.robot:
            self._joined.set()
            self._wake.set()

    # the link thread ------------------------------------------------------------------------

    def _run(self) -> None:
        next_catchup = 0.0
        while not self._closed:
            self._wake.wait(IDLE_S)
            self._wake.clear()
            try:
                self._publish_pending()
                self._answer_queries()
                now = time.monotonic()
                if now >= next_catchup or self._joined.is_set():
                    self._joined.clear()
                    self._catch_up()
                    next_catchup = now + self.cfg.catchup_s
            except Exception as err:  # a failed put or read must not end the robot's run: said, retried
                if not self._closed:
                    log.warning("team %s: %s", self.team, err)

    def _publish_pending(self) -> None:
        with self._lock:
            pending = list(self._outbox)
            self._outbox.clear()
        if not pending:
            return
        origins = self._archive.origins()
        for v in pending:
            data = self._archive.keyframe(v, origins)
            # BLOCK: wait for room in the TX queue (this thread, not the loop) rather than drop
            self.session.put(vertex_key(self.team, self.robot, v), data, congestion_control=self._block)
            with self._lock:
                self.stats.published += 1
                self.stats.published_bytes.append(len(data))

    def _answer_queries(self) -> None:
        while (query := self._queries.try_recv()) is not None:
            with query:
                self._answer(query)
        while (query := self._status_queries.try_recv()) is not None:
            with query:
                query.reply(f"onboard/{self.team}/{self.robot}/status", json.dumps(self.status()))

    def _answer(self, query: Any) -> None:
        have = parse_have(query.payload.to_bytes() if query.payload is not None else b"")
        if have is None:
            return  # not a catch-up query of ours: nothing to answer
        ranges, limit = have
        origins = self._archive.origins()
        fresh = self._archive.recent(LIVE_GRACE_S)  # on their way live: a second copy would only cost
        sent = 0
        for v, (robot, remote) in origins.items():
            if sent >= limit:
                break
            if v in fresh or any(lo <= remote <= hi for lo, hi in ranges.get(robot, ())):
                continue
            query.reply(vertex_key(self.team, robot, remote), self._archive.keyframe(v, origins, FLAG_CATCHUP),
                        congestion_control=self._block)
            sent += 1
        with self._lock:
            self.stats.answered += sent

    def _catch_up(self) -> None:
        with self._lock:
            room = self.cfg.queue - len(self._inbox)
        if room <= 0 or len(self.members()) < 2:
            return
        have = self._archive.held()
        with self._lock:
            waiting = set(self._waiting_ids)
        for robot, remote in waiting:  # what waits in the inbox needs no second copy
            if remote >= 0:
                have.setdefault(robot, []).append(remote)
        payload = json.dumps({"have": {r: to_ranges(sorted(set(ids))) for r, ids in have.items()},
                              "max": min(room, MAX_REPLIES)})
        # no consolidation: replies stream in as the peers send them (the ingest drops duplicates)
        self.session.get(f"onboard/{self.team}/*/vertex/*", self._on_reply, payload=payload,
                         timeout=QUERY_TIMEOUT_S, consolidation=import_zenoh().ConsolidationMode.NONE)

    def status(self) -> dict[str, Any]:
        """This robot's counts for ``team status``: its own vertices, the others' it holds, stats."""
        held = {r: len(ids) for r, ids in self._archive.held().items()}
        s = self.snapshot()
        return {"robot": self.robot, "phase": self.phase, "vertices": held.get(self.robot, 0), "held": held,
                "members": self.members(), "stats": s.counts()}

    def team_status(self, timeout_s: float = 1.0) -> list[dict[str, Any]]:
        """Every member's status (blocks up to ``timeout_s``: not for the control loop)."""
        return query_status(self.session, self.team, timeout_s)


def query_status(session: Any, team: str, timeout_s: float) -> list[dict[str, Any]]:
    """The status answers of the team's robots, by robot id (malformed answers skipped)."""
    out = []
    for reply in session.get(f"onboard/{team}/*/status", timeout=timeout_s):
        if reply.ok is None or len(reply.ok.payload) > MAX_QUERY_BYTES:
            continue
        try:
            obj = json.loads(reply.ok.payload.to_bytes())
        except ValueError:
            continue
        if isinstance(obj, dict) and isinstance(obj.get("robot"), str) and isinstance(obj.get("held"), dict):
            out.append(obj)
    return sorted(out, key=lambda o: str(o["robot"]))


def to_ranges(ids: list[int]) -> list[list[int]]:
    """Sorted ids as inclusive ranges: [0, 1, 2, 5] -> [[0, 2], [5, 5]]."""
    out: list[list[int]] = []
    for i in ids:
        if out and i == out[-1][1] + 1:
            out[-1][1] = i
        else:
            out.append([i, i])
    return out


def parse_have(data: bytes) -> tuple[dict[str, list[tuple[int, int]]], int] | None:
    """A catch-up query's (robot -> held id ranges, reply limit), or None when it is not one."""
    if not data or len(data) > MAX_QUERY_BYTES:
        return None
    try:
        obj = json.loads(data)
    except (ValueError, RecursionError):
        return None
    if not isinstance(obj, dict) or not isinstance(obj.get("have"), dict) or not isinstance(obj.get("max"), int):
        return None
    ranges: dict[str, list[tuple[int, int]]] = {}
    for robot, rs in obj["have"].items():
        if not isinstance(rs, list) or not all(isinstance(r, list) and len(r) == 2
                                               and all(isinstance(x, int) for x in r) for r in rs):
            return None
        ranges[robot] = [(int(lo), int(hi)) for lo, hi in rs]
    return ranges, max(0, min(int(obj["max"]), MAX_REPLIES))
