"""dynamic_reconfigure for localization_node, generated from the one parameter table.

Two configurations, one per table, each row with ``dynamic=True``:

    ModelParams       semloc.core.Params          server at ~          (~alpha, ~kappa, ...)
    PipelineSettings  semloc.pipeline.PipelineConfig  server at ~pipeline  (~pipeline/step_policy, ...)

so that the names dynamic_reconfigure reads and writes are the node's own
parameter names. ``cfg/<Name>.cfg`` only calls :func:`generate`; catkin runs
it at build time (``generate_dynamic_reconfigure_options`` in CMakeLists.txt)
to make ``semloc.cfg.<Name>Config``.
"""
from __future__ import annotations

import math

from semloc.core.params import ParamError, ParamTable


def tables() -> dict:
    """{config name: (table, namespace under the node)}."""
    from semloc.core.params import Params
    from semloc.pipeline.segment import PipelineConfig

    return {"ModelParams": (Params, ""), "PipelineSettings": (PipelineConfig, "pipeline")}


def dynamic_rows(table) -> list:
    return [r for r in table.spec() if r.dynamic]


def _description(row) -> str:
    text = f"{row.help} ({row.describe_range()})" + (f", docs/model.md {row.section}" if row.section else "")
    return text.replace('"', "").replace("'", "")  # the generator refuses quotes


def generate(name: str) -> None:
    """The body of cfg/<name>.cfg: define every dynamic row of the table and generate."""
    from dynamic_reconfigure.parameter_generator_catkin import ParameterGenerator, bool_t, double_t, int_t, str_t

    table, _ = tables()[name]
    gen = ParameterGenerator()
    types = {float: double_t, int: int_t, bool: bool_t, str: str_t}
    for row in dynamic_rows(table):
        kw = {}
        if row.low is not None and row.type in (int, float):
            kw["min"] = row.type(row.low)
        if row.high is not None and row.type in (int, float) and math.isfinite(row.high):
            kw["max"] = row.type(row.high)
        if row.choices:
            kw["edit_method"] = gen.enum([gen.const(c, str_t, c, c) for c in row.choices], _description(row))
        gen.add(row.name, types[row.type], 0, _description(row), row.default, **kw)
    raise SystemExit(gen.generate("semloc", "localization_node", name))


def apply(table_value: ParamTable, config: dict) -> ParamTable:
    """A table value with the dynamic rows taken from a dynamic_reconfigure config (checked)."""
    changes = {}
    for row in dynamic_rows(type(table_value)):
        if row.name in config:
            changes[row.name] = type(table_value).coerce(row.name, config[row.name])
    return table_value.updated(changes)


__all__ = ["ParamError", "apply", "dynamic_rows", "generate", "tables"]
