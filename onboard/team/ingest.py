"""Received keyframes into the map, on the map's one writer (issue 15).

:class:`TeamIngest` runs where the robot's own keyframes are written: after each mapping
perception job (a worker thread on a robot, inline on a simulated clock; see
:class:`onboard.app.MappingMode`), never on a Zenoh thread and never in the control tick's own
work. Each job inserts at most ``team.ingest_per_job`` received keyframes, so a flood is
rate-limited (what waits beyond ``team.queue`` is dropped and counted by the link, and comes
again with the next catch-up). A keyframe goes in through the same duplicate-aware path as
``map merge`` (:func:`onboard.vision.merge.insert_other`: localized against the map, matched
features shared, verified edges made), in one transaction with its origin, so a keyframe that
arrives twice, late or out of order changes nothing: its origin is already held. A keyframe
whose key (``onboard/<team>/<robot>/vertex/<id>``) names another origin than its contents is
dropped as malformed: the key is what catch-up and the ids already held go by. The
sender's own edges are added where both ends are in the map.
"""

from __future__ import annotations

import contextlib
import logging
import time
from collections.abc import Iterator

from onboard.config import Config
from onboard.errors import TeamMessageError
from onboard.team.codec import FLAG_CATCHUP, Keyframe, decode
from onboard.team.link import TeamLink, team_robot
from onboard.vision.localize import LocalizeResult
from onboard.vision.mapping import Mapper
from onboard.vision.merge import insert_other

log = logging.getLogger(__name__)


class TeamIngest:
    """Publishes the robot's inserted vertices and drains the team's into ``mapper``."""

    def __init__(self, mapper: Mapper, link: TeamLink, per_job: int) -> None:
        self.mapper, self.link, self.per_job = mapper, link, per_job
        #: (robot, remote id) -> local vertex of every team mate's keyframe in the map
        self.local = mapper.store.origins()

    def after_job(self, res: LocalizeResult) -> None:
        """The mapping job's hook: publish a vertex it inserted, then drain a few received ones."""
        if res.inserted and res.vertex is not None:
            self.link.publish(res.vertex)
        self.drain(self.per_job)

    def drain(self, limit: int) -> int:
        """Insert up to ``limit`` received keyframes; the number inserted."""
        inserted = 0
        for data, arrived, named in self.link.take(limit):
            inserted += self._ingest(data, arrived, named)
        return inserted

    def _ingest(self, data: bytes, arrived: float, named: tuple[str, int]) -> int:
        """Insert one message; ``named``: the origin its key names (``<robot>/vertex/<id>``)."""
        try:
            kf = decode(data, self.link.max_bytes)
            key = (kf.origin, kf.remote)
            if key != named:  # a catch-up answer may come from any mate, but its key names the origin
                raise TeamMessageError(f"key names {named[0]}/vertex/{named[1]}, "
                                       f"the keyframe is {kf.origin}/vertex/{kf.remote}")
        except TeamMessageError as err:
            self.link.count("malformed")
            log.warning("team %s: a keyframe message dropped: %s", self.link.team, err)
            return 0
        if kf.origin == self.link.robot or key in self.local:
            self.link.count("duplicates")
            return 0
        res = insert_other(self.mapper, kf.descriptors, kf.pixel, kf.canonical, kf.scale, kf.orientation,
                           kf.camera, kf.source, kf.robot, kf.thumbnail, origin=key)
        if res.vertex is None:  # no features to insert
            self.link.count("malformed")
            return 0
        self.local[key] = res.vertex
        self._add_edges(res.vertex, kf)
        self.link.count("caught_up" if kf.flags & FLAG_CATCHUP else "inserted")
        if not kf.flags & FLAG_CATCHUP:
            self.link.note_latency(time.time() - kf.sent, arrived - kf.sent)
        return 1

    def _add_edges(self, vertex: int, kf: Keyframe) -> None:
        n = self.mapper.n_vertices
        received = set(self.local.values())
        ends = []
        for robot, remote, w in kf.edges:
            if robot == self.link.robot:  # one of ours: its id here is its id
                other = remote if remote < n and remote not in received else None
            else:
                other = self.local.get((robot, remote))
            if other is not None and other != vertex:
                ends.append((vertex, other, w))
        if ends:
            self.mapper.add_edges(ends)


@contextlib.contextmanager
def join_team(cfg: Config, mapper: Mapper) -> Iterator[TeamIngest | None]:
    """The team's ingest for ``mapper`` while the block runs (None when ``team.enabled`` is off);
    the robot leaves the team (its session closed) however the block ends."""
    if not cfg.team.enabled:
        yield None
        return
    link = TeamLink(cfg.team, team_robot(cfg.team, cfg.robot.name), mapper.store.path, mapper.store.meta)
    try:
        yield TeamIngest(mapper, link, cfg.team.ingest_per_job)
    finally:
        link.close()
