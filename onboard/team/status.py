"""``onboard team status``: who is on the team, what each holds and how far behind it is.

A short-lived observer session (it listens nowhere and connects to the configured robot's
endpoints) reads the liveliness tokens (membership) and each member's status queryable.
A member is *behind* by the vertices other members have of their own that it does not hold.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

from onboard.config import TeamConfig
from onboard.team.link import open_session, query_status, zenoh_config

#: pause between two rounds of asking (s)
ROUND_S = 0.3


@dataclass(frozen=True)
class Member:
    robot: str
    alive: bool
    phase: str
    vertices: int  # its own
    holds: int  # every vertex in its map
    behind: int | None  # None: it did not answer


def team_members(cfg: TeamConfig, timeout_s: float = 3.0) -> list[Member]:
    """The team's members (liveliness) and their answers (status queryables).

    In peer mode the observer reaches the robots it connects to at once and the others as
    Zenoh's gossip connects it to them, so it asks again until two rounds agree and every
    live member answered, or ``timeout_s``."""
    local = [e.replace("0.0.0.0", "127.0.0.1").replace("[::]", "[::1]") for e in cfg.endpoints("listen")]
    session = open_session(zenoh_config(cfg, listen=[], connect=[*cfg.endpoints("connect"), *local]))
    deadline = time.monotonic() + timeout_s
    seen: tuple[set[str], dict[str, dict[str, Any]]] | None = None
    try:
        while True:
            left = max(0.2, deadline - time.monotonic())
            alive = {str(r.ok.key_expr).split("/")[2] for r in
                     session.liveliness().get(f"onboard/{cfg.name}/*/alive", timeout=min(1.0, left)) if r.ok}
            answers = {str(s["robot"]): s for s in query_status(session, cfg.name, min(1.0, left))}
            settled = seen is not None and seen[0] == alive and alive <= set(answers)
            seen = (alive, answers)
            if settled or time.monotonic() >= deadline:
                break
            time.sleep(ROUND_S)
    finally:
        session.close()
    return members(*seen)


def members(alive: set[str], answers: dict[str, dict[str, Any]]) -> list[Member]:
    """Members from the tokens alive and the status answers (robot -> its status JSON)."""
    own = {r: _int(a.get("vertices")) for r, a in answers.items()}
    out = []
    for robot in sorted(alive | set(answers)):
        a = answers.get(robot)
        if a is None:
            out.append(Member(robot, robot in alive, "?", 0, 0, None))
            continue
        held = {str(k): _int(v) for k, v in a["held"].items()}
        behind = sum(max(0, n - held.get(r, 0)) for r, n in own.items() if r != robot)
        out.append(Member(robot, robot in alive, str(a.get("phase", "?")), own[robot], sum(held.values()), behind))
    return out


def _int(x: Any) -> int:
    return x if isinstance(x, int) and not isinstance(x, bool) and x >= 0 else 0
