"""A team of robots building one map at once over Eclipse Zenoh (issue 15; paper Section VI).

:mod:`.codec` (a keyframe as bytes), :mod:`.archive` (the map file read back as keyframes),
:mod:`.link` (the Zenoh session: publish, receive, catch-up, membership), :mod:`.ingest` (the
team's keyframes into the map, on the map's writer), :mod:`.status` (``onboard team status``).
Zenoh is the optional extra ``team``; without it a robot maps alone as before.
"""
