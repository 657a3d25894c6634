"""The parameter tables of docs/ros.md and docs/model.md, generated from the code.

    python -m semloc.ros.paramdoc            # rewrite the tables in docs/ros.md, docs/model.md, docs/pipeline.md,
                                             # docs/perception.md
    python -m semloc.ros.paramdoc --check    # exit 1 if a table differs from the code (the tests run this)

Each table stands in its document between ``<!-- params:NAME -->`` and
``<!-- /params:NAME -->``; NAME is a node (``localization_node``, ...: its
parameters), ``iface_<node>`` (its topics, services and transforms, from the
module's ``INTERFACE``; tests/test_ros_citizen.py checks them against a real
roscore) or a table (``Params``, ``PipelineConfig``). Nothing here imports rospy.
"""
from __future__ import annotations

import argparse
import os
import re
import sys

NODES = ("camera_node", "recognition_node", "localization_node", "zenoh_bridge", "mapping_node")


def node_params() -> dict:
    """{node name: its list of Param}, imported from the node modules."""
    import importlib

    return {n: importlib.import_module(f"semloc.ros.{n}").PARAMS for n in NODES}


def _cell(text) -> str:
    return str(text).replace("|", "\\|")


def node_table(params) -> str:
    rows = ["| parameter | type | default | meaning |", "|---|---|---|---|"]
    for p in params:
        rows.append(f"| `~{p.name}` | {p.doc_type()} | {p.doc_default()} | {_cell(p.help)} |")
    return "\n".join(rows)


def interface_table(ifaces) -> str:
    """A node's topics, services and transforms (its ``INTERFACE``) as a table."""
    kinds = {"pub": "publishes", "sub": "subscribes", "srv": "service", "tf": "tf"}
    rows = ["| | name | type | when | meaning |", "|---|---|---|---|---|"]
    for i in ifaces:
        rows.append(f"| {kinds[i.kind]} | `{i.name}` | {_cell(i.type)} | {_cell(i.when) or 'always'} | "
                    f"{_cell(i.help)} |")
    return "\n".join(rows)


def model_table(table) -> str:
    rows = ["| name | symbol | default | range | section | meaning |", "|---|---|---|---|---|---|"]
    for s in table.spec():
        d = s.default
        d = ("true" if d else "false") if isinstance(d, bool) else (f'"{d}"' if isinstance(d, str) else f"{d!r}")
        rows.append(f"| `{s.name}` | {s.symbol} | `{d}` | {_cell(s.describe_range())} | {s.section} | "
                    f"{_cell(s.help)} |")
    return "\n".join(rows)


def tables() -> dict:
    from semloc.core.params import Params
    from semloc.perception.detectors import DetectorConfig
    from semloc.pipeline.segment import PipelineConfig

    import importlib

    out = {n: node_table(p) for n, p in node_params().items()}
    for n in NODES:
        out["iface_" + n] = interface_table(importlib.import_module(f"semloc.ros.{n}").INTERFACE)
    out["Params"] = model_table(Params)
    out["PipelineConfig"] = model_table(PipelineConfig)
    out["DetectorConfig"] = model_table(DetectorConfig)
    from semloc.mapping.builder import MappingConfig

    out["MappingConfig"] = model_table(MappingConfig)
    return out


def update(text: str, generated: dict) -> str:
    """``text`` with every marked table replaced by its generated version."""
    def sub(m):
        name = m.group(1)
        if name not in generated:
            return m.group(0)
        return f"<!-- params:{name} -->\n{generated[name]}\n<!-- /params:{name} -->"

    return re.sub(r"<!-- params:(\w+) -->.*?<!-- /params:\1 -->", sub, text, flags=re.S)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true", help="only check; exit 1 where a table differs")
    ap.add_argument("--root", default=os.getcwd(), help="the repository (default: the working directory)")
    args = ap.parse_args(argv)
    gen = tables()
    bad = []
    for doc in ("docs/ros.md", "docs/model.md", "docs/pipeline.md", "docs/perception.md"):
        path = os.path.join(args.root, doc)
        if not os.path.isfile(path):
            continue
        text = open(path, encoding="utf-8").read()
        new = update(text, gen)
        if new != text:
            bad.append(doc)
            if not args.check:
                with open(path, "w", encoding="utf-8") as fh:
                    fh.write(new)
    if args.check and bad:
        print(f"parameter tables out of date in {', '.join(bad)}: run python -m semloc.ros.paramdoc", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
