"""The examples in the docs run: every ```yaml block of docs/map-format.md is a
loadable map, and the event example of docs/localize.md is a valid event."""
import json
import os
import re

import yaml

from semloc.core import load_map, parse_event, parse_map

DOCS = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "docs")


def blocks(name, lang):
    text = open(os.path.join(DOCS, name), encoding="utf-8").read()
    return re.findall(rf"```{lang}\n(.*?)```", text, flags=re.S)


def test_map_format_example_loads():
    found = blocks("map-format.md", "yaml")
    assert found
    for b in found:
        w = parse_map(yaml.safe_load(b))
        assert w.N >= 1 and len(w.levels) >= 2


def test_localize_event_example_is_valid(uc3m_path):
    world = load_map(uc3m_path)
    (b,) = blocks("localize.md", "json")
    ev = parse_event(json.loads(b), world)
    assert ev.detections[0].p == 0.9 and ev.scene is not None


def test_api_core_example_runs(capsys):
    """docs/api.md's first example (the core on its own) runs as written."""
    code = blocks("api.md", "python")[0]
    exec(compile(code, "docs/api.md", "exec"), {})
    out = capsys.readouterr().out
    assert "(20,) (3,)" in out and "node" in out and "P(S^G) =" in out
