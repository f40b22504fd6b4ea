"""``onboard bench places`` (issue 12): every random view is accounted for, and the views taken
as places are scored against the ground truth of the mapping run."""

from __future__ import annotations

import json
import subprocess
import sys

from onboard.bench.places import run


def test_every_view_is_a_place_right_or_wrong_or_refused() -> None:
    doc = run("default", "create", queries=12, seed=3, route_length_m=6.0)
    assert sum(doc["statuses"].values()) == 12
    assert doc["right"] + doc["wrong"] + doc["turned_away"] == doc["statuses"].get("ok", 0)
    assert doc["accepted"] == doc["right"] + doc["wrong"] == doc["right"] + len(doc["wrong_places"])
    assert doc["right"] >= 1  # the P3-AT finds itself in the Create's map
    for w in doc["wrong_places"]:
        assert w["m"] > 1.0 or w["deg"] > 45.0


def test_the_cli_prints_one_json_document_and_refuses_a_bad_world() -> None:
    ok = subprocess.run([sys.executable, "-m", "onboard", "bench", "places", "--queries", "3", "--route-m", "4",
                         "--seed", "2", "--json"], capture_output=True, text=True, check=False)
    assert ok.returncode == 0, ok.stderr
    doc = json.loads(ok.stdout)
    assert (doc["world"], doc["mapper"], doc["navigator"], doc["queries"]) == ("default", "create", "p3at", 3)
    bad = subprocess.run([sys.executable, "-m", "onboard", "bench", "places", "--world", "moon"],
                         capture_output=True, text=True, check=False)
    assert bad.returncode == 2 and "moon" in bad.stderr and "Traceback" not in bad.stderr
