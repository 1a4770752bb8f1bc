"""Every field of every channel of every shipped scenario's log has a description with its
unit (what Foxglove shows), read back from the MCAP's JSON Schemas with the mcap reader.
The logs are those of the session's smoke runs (conftest ``shipped_smoke_run``: three
updates as shipped, the runs test_conformance checks): a channel is made by the first
message on it, and the channels of three updates are those of 1 s (checked for every shipped
scenario when this changed, except that a 1 s run of aircraft_nmpc_tracking also logs a
/controller/event, whose schema the logs of other scenarios carry)."""

from __future__ import annotations

import json

import pytest
import yaml
from mcap.reader import make_reader

from conftest import SCENARIOS
from rampc_cli.record.fields import FIELDS
from rampc_cli.record.mcap_sink import message_schema

SHIPPED = [pytest.param(p.stem, marks=[pytest.mark.slow] if yaml.safe_load(p.read_text())["controller"]["type"] == "eampc" else [])
           for p in sorted(SCENARIOS.glob("*.yaml")) if not p.stem.endswith("_hw")]  # slow: partition builds


def undescribed(mcap_path) -> list[str]:
    out = []
    with open(mcap_path, "rb") as f:
        summary = make_reader(f).get_summary()
    for schema in summary.schemas.values():
        js = json.loads(schema.data)
        for key, prop in js.get("properties", {}).items():
            if not prop.get("description"):
                out.append(f"{js['title']}.{key}")
    return out


@pytest.mark.parametrize("name", SHIPPED)
def test_every_field_of_a_shipped_scenarios_log_has_a_description(name, shipped_smoke_run):
    run = shipped_smoke_run(name)
    assert run.status == "completed", run.error
    assert undescribed(run.run_dir.mcap) == []


def test_descriptions_carry_the_plants_units():
    signals = {"/truth/x": {"x": {"names": ["p", "v"], "unit": "m,m/s", "description": "true state"}},
               "/plant/u": {"u": {"names": ["a"], "unit": "m/s^2", "description": "applied input"}}}
    s = message_schema("/controller/prediction", {"t": [0.0], "x": [[0, 0]], "u": [[0]]}, signals)
    props = s["properties"]
    assert props["x"]["description"].endswith("[[m,m/s]]") and props["u"]["description"].endswith("[m/s^2]")
    assert props["t"]["description"].endswith("[s]")
    m = message_schema("/monitor/omega", {"t": 0.0, "step": 0, "value": 1.0, "bound": 2.0, "ratio": 0.5}, {})
    assert all(m["properties"][k].get("description") for k in ("value", "bound", "ratio"))
    assert "[dimensionless]" in m["properties"]["ratio"]["description"]
    # an unknown topic's field stays undescribed (the walk above would then fail)
    assert "description" not in message_schema("/new/topic", {"q": 1.0}, {})["properties"]["q"]


def test_the_catalogue_describes_fields_the_code_logs():
    """No stale entries: every catalogued topic is one the package writes (grep of the source)."""
    from pathlib import Path

    src = "\n".join(p.read_text(encoding="utf-8") for p in (Path(__file__).resolve().parents[2] / "rampc_cli").rglob("*.py"))
    for topic in FIELDS:
        assert topic.endswith("*") or f'"{topic}"' in src, topic
