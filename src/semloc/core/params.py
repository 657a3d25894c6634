"""Parameter tables: the one source of every tunable number's name, type, default, range and help.

A table is a frozen dataclass deriving from :class:`ParamTable` whose fields
are declared with :func:`param`. Everything else is derived from it:
validation (:meth:`ParamTable.__post_init__`), strict coercion of text and
YAML values (:meth:`ParamTable.coerce`), overrides with "did you mean"
errors (:meth:`ParamTable.updated`), the ROS parameter list of the nodes, the
dynamic_reconfigure definitions, and the parameter tables of docs/ros.md and
docs/model.md (``scripts/param_tables.py``). Two tables exist:
:class:`Params` here (the model, docs/model.md) and
:class:`semloc.pipeline.PipelineConfig` (frames to steps, docs/model.md §11).

Values are strict: a boolean is ``true``/``false`` (YAML) or a Python bool —
never the string ``"false"`` or a number; numbers must be finite and inside
their range; an integer parameter refuses ``2.5`` and ``true``.
"""
from __future__ import annotations

import difflib
import math
from dataclasses import MISSING, asdict, dataclass, field, fields, replace
from typing import Any, Mapping, Optional, Sequence

from semloc.core.errors import CoreError

__all__ = ["ParamError", "ParamSpec", "ParamTable", "Params", "closest_name", "param"]


class ParamError(CoreError):
    """A parameter with a bad name or value; the message names it."""


@dataclass(frozen=True)
class ParamSpec:
    """One row of a parameter table (derived from a field of a :class:`ParamTable`)."""

    name: str
    type: type  # float, int, bool or str
    default: Any
    help: str
    section: str = ""  # where docs/model.md specifies it, e.g. "§2"
    symbol: str = ""  # its symbol in docs/model.md, e.g. "κ"
    low: Optional[float] = None  # inclusive bounds (numbers)
    high: Optional[float] = None
    choices: Optional[tuple] = None  # allowed values (strings)
    dynamic: bool = True  # may change while a filter runs (dynamic_reconfigure)

    def describe_range(self) -> str:
        if self.choices:
            return " | ".join(map(str, self.choices))
        if self.type is bool:
            return "true | false"
        if self.low is not None and self.high is not None:
            return f"[{self.low:g}, {self.high:g}]"
        if self.low is not None:
            return f">= {self.low:g}"
        if self.high is not None:
            return f"<= {self.high:g}"
        return "any"


def param(default, help: str, section: str = "", symbol: str = "", low=None, high=None, choices=None,
          dynamic: bool = True):
    """A field of a :class:`ParamTable` with its documentation and range."""
    return field(default=default, metadata={"help": help, "section": section, "symbol": symbol, "low": low,
                                            "high": high, "choices": tuple(choices) if choices else None,
                                            "dynamic": dynamic})


def closest_name(name: str, names: Sequence[str]) -> Optional[str]:
    """The valid name nearest to a mistyped one (None when nothing is close)."""
    hits = difflib.get_close_matches(str(name), list(names), n=1, cutoff=0.6)
    if hits:
        return hits[0]
    tail = str(name).rsplit("/", 1)[-1]  # "~step_policy" for "~pipeline/step_policy", and back
    for n in names:
        if n.rsplit("/", 1)[-1] == tail:
            return n
    return None


def _number_ok(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(float(v))


@dataclass(frozen=True)
class ParamTable:
    """Base of the parameter tables: validation and overrides derived from the fields."""

    #: what the table is called in error messages ("parameter", "pipeline setting")
    _what = "parameter"

    def __post_init__(self):
        for spec in self.spec():
            v = getattr(self, spec.name)
            self._check(spec, v)

    # ------------------------------------------------------------ the table
    @classmethod
    def spec(cls) -> list[ParamSpec]:
        """The rows of this table, in declaration order."""
        out = []
        for f in fields(cls):
            if f.name.startswith("_"):
                continue
            md = f.metadata
            typ = f.type if isinstance(f.type, type) else {"float": float, "int": int, "bool": bool,
                                                           "str": str}[str(f.type)]
            default = f.default if f.default is not MISSING else None
            out.append(ParamSpec(f.name, typ, default, md.get("help", ""), md.get("section", ""),
                                 md.get("symbol", ""), md.get("low"), md.get("high"), md.get("choices"),
                                 md.get("dynamic", True)))
        return out

    @classmethod
    def names(cls) -> list[str]:
        return [s.name for s in cls.spec()]

    @classmethod
    def row(cls, name: str) -> ParamSpec:
        for s in cls.spec():
            if s.name == name:
                return s
        raise cls._unknown([name])

    @classmethod
    def _unknown(cls, names) -> ParamError:
        from semloc.util import short_repr

        parts = []
        for n in names:
            hint = closest_name(str(n)[:100], cls.names())
            parts.append(short_repr(n) + (f" (did you mean {hint!r}?)" if hint else ""))
        return ParamError(f"unknown {cls._what}(s) {', '.join(parts)}; known: {', '.join(cls.names())}")

    # ------------------------------------------------------------ values
    @classmethod
    def _check(cls, spec: ParamSpec, v) -> None:
        def bad(why: str):
            from semloc.util import short_repr

            raise ParamError(f"{cls._what} {spec.name}={short_repr(v)}: {why}")

        if spec.type is bool:
            if not isinstance(v, bool):
                bad("must be true or false")
        elif spec.type is int:
            if isinstance(v, bool) or not isinstance(v, int):
                bad("must be an integer")
            if abs(v) >= 2 ** 63:
                bad("out of range")
        elif spec.type is float:
            if not _number_ok(v):
                bad("must be a finite number")
        elif spec.type is str:
            if not isinstance(v, str):
                bad("must be a string")
        if spec.choices is not None and v not in spec.choices:
            bad("must be one of " + ", ".join(repr(c) for c in spec.choices))
        if spec.type in (int, float):
            if spec.low is not None and v < spec.low:
                bad(f"must be >= {spec.low:g}" + (f" (range {spec.describe_range()})" if spec.high is not None else ""))
            if spec.high is not None and v > spec.high:
                bad(f"must be <= {spec.high:g} (range {spec.describe_range()})")

    @classmethod
    def coerce(cls, name: str, value):
        """A value for parameter ``name`` from YAML, JSON, rosparam or Python, strictly checked.

        ``float`` parameters take integers (``1`` → ``1.0``); nothing else is
        converted: ``"false"`` is not a boolean, ``2.5`` not an integer,
        ``.inf`` and NaN are refused. Raises ParamError naming the parameter.
        """
        spec = cls.row(name)
        v = value
        if spec.type is float and isinstance(v, int) and not isinstance(v, bool):
            if abs(v) > 2 ** 63:  # a 400-digit integer is no number of ours (and float() would overflow)
                raise ParamError(f"{cls._what} {name}={str(v)[:20]}...: out of range")
            v = float(v)
        cls._check(spec, v)
        return v

    @classmethod
    def parse_text(cls, name: str, text: str):
        """A value from command-line text (``--param NAME=VALUE``): YAML scalar syntax, then :meth:`coerce`."""
        import yaml

        spec = cls.row(name)
        if spec.type is str:
            return cls.coerce(name, text)
        if len(text) > 64:
            raise ParamError(f"{cls._what} {name}: value of {len(text)} characters is not a {spec.type.__name__}")
        try:
            v = yaml.safe_load(text)
        except (yaml.YAMLError, ValueError, TypeError, OverflowError):  # `!!int x` raises ValueError
            raise ParamError(f"{cls._what} {name}={text!r}: not a {spec.type.__name__}") from None
        if spec.type is float and isinstance(v, str):
            # YAML 1.1 reads an exponent without a dot (1e-3, 2E6) as a string; the command line means a number
            try:
                v = float(v.strip())
            except ValueError:
                pass
        return cls.coerce(name, v)

    def updated(self, overrides: Optional[Mapping[str, Any]]):
        """A copy with ``overrides`` applied (each value checked by :meth:`coerce`).

        Unknown names are an error naming them and the closest valid name.
        """
        if not overrides:
            return self
        if not isinstance(overrides, Mapping):
            raise ParamError(f"{self._what}s must be a mapping of name: value, got {type(overrides).__name__}")
        unknown = [k for k in overrides if k not in self.names()]
        if unknown:
            raise self._unknown(unknown)
        return replace(self, **{k: self.coerce(k, v) for k, v in overrides.items()})

    def as_dict(self) -> dict:
        return {k: v for k, v in asdict(self).items() if not k.startswith("_")}

    def changed(self) -> dict:
        """The values that differ from the table's defaults."""
        defaults = type(self)().as_dict()
        return {k: v for k, v in self.as_dict().items() if defaults[k] != v}


@dataclass(frozen=True)
class Params(ParamTable):
    """The model's parameters (docs/model.md): every number the model fixes, and
    the documented choices it leaves open. Set them in a map's ``params:``,
    with ``semloc localize --param NAME=VALUE``, or as ROS parameters ``~NAME``
    of localization_node."""

    p_stay: float = param(0.2, "probability of staying at a node", "§2", "p_stay", 0.0, 1.0)
    kappa: float = param(2.0, "GUC concentration", "§3", "κ", 0.0)
    eps_guc: float = param(0.05, "GUC floor", "§3", "ε_g", 0.0, 1.0)
    eps_obs: float = param(0.05, "observation floor", "§4", "ε_o", 0.0, 1.0)
    alpha: float = param(0.0, "kidnap-recovery mixing (0 = off)", "§5", "α", 0.0, 1.0)
    tau_assign: float = param(0.5, "supernode probability needed to buffer scene vectors", "§8", "τ_a", 0.0, 1.0)
    n_assign: int = param(10, "scene vectors needed to assign a label", "§8", "n_a", 1)
    relabel: bool = param(False, "revise a learned scene label when later evidence disagrees strongly (off: the "
                                 "paper's rule, labels frozen)", "§14")
    relabel_n: int = param(10, "scene vectors of a labelled supernode weighed by the revision", "§14", "n_r", 1)
    relabel_margin: float = param(1.0, "mean log-evidence per vector by which another scene must beat the label",
                                  "§14", "δ_r", 0.0)
    feedback: bool = param(False, "use P(s^G) as the next prior", "§9", dynamic=True)
    unlabelled_weight: str = param("uniform", '"uniform": an unlabelled supernode is weighed 1/K in Eq. 5 (the '
                                              'paper); "max": by the step\'s largest scene probability, so a label '
                                              "can count against its room but never for it over an unlabelled one",
                                   "§9", choices=("uniform", "max"))
    multi_object: str = param("single", '"single": the most confident detection (the paper); "product": every '
                                        "detection of a step multiplies its likelihood", "§4",
                              choices=("single", "product"))
    derive_bearing: bool = param(False, "derive a missing β_ji from node headings h_i − h_j", "§3",
                                 dynamic=False)
    tie_tol: float = param(1e-9, "states within this of the maximum are a tie", "§6", "", 0.0)
    pose_estimate: str = param("mean", '"mean": the metric pose is the posterior mean of the node positions; '
                                       '"map": the MAP node\'s position', "§15", choices=("mean", "map"))
    pose_sigma: float = param(0.5, "spread of the robot's position around a node it is at (m)", "§15", "σ_p", 0.0,
                              100.0)
    yaw_sigma: float = param(0.2, "spread of the robot's heading around a node's heading (rad)", "§15", "σ_θ", 0.0,
                             math.pi)
