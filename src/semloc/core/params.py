"""Model parameters (docs/model.md defaults), overridable from the map file or node parameters."""
from __future__ import annotations

from dataclasses import asdict, dataclass, fields, replace
from typing import Any, Mapping


class ParamError(ValueError):
    """A parameter with a bad name or value; the message names it."""


@dataclass(frozen=True)
class Params:
    """Every number docs/model.md fixes, plus the documented choices it leaves open.

    docs/model.md:
      p_stay      §2  probability of staying at a node                  0.2
      kappa       §3  GUC concentration κ                               2.0
      eps_guc     §3  GUC floor ε_g                                     0.05
      eps_obs     §4  observation floor ε_o                             0.05
      alpha       §5  kidnap-recovery mixing α (0 = off)                0.0
      tau_assign  §8  supernode probability needed to buffer scenes τ_a 0.5
      n_assign    §8  scene vectors needed to assign a label n_a        10
      feedback    §9  use P(s^G) as the next prior                      False
    Choices docs/model.md leaves open (documented in docs/model.md):
      multi_object   §4  "single" (paper: most confident detection) or
                         "product" (independent detections multiply)   "single"
      derive_bearing §3  derive a missing β_ji from node headings h_i − h_j False
      tie_tol        §6,10 states within this of the maximum are a tie  1e-9
    """

    p_stay: float = 0.2
    kappa: float = 2.0
    eps_guc: float = 0.05
    eps_obs: float = 0.05
    alpha: float = 0.0
    tau_assign: float = 0.5
    n_assign: int = 10
    feedback: bool = False
    multi_object: str = "single"
    derive_bearing: bool = False
    tie_tol: float = 1e-9

    def __post_init__(self):
        def need(ok: bool, name: str, why: str):
            if not ok:
                raise ParamError(f"parameter {name}={getattr(self, name)!r}: {why}")

        for name in ("p_stay", "eps_guc", "eps_obs", "alpha", "tau_assign"):
            v = getattr(self, name)
            need(isinstance(v, (int, float)) and not isinstance(v, bool) and 0.0 <= v <= 1.0, name, "must be a number in [0, 1]")
        need(isinstance(self.kappa, (int, float)) and not isinstance(self.kappa, bool) and self.kappa >= 0, "kappa", "must be a number >= 0")
        need(isinstance(self.n_assign, int) and not isinstance(self.n_assign, bool) and self.n_assign >= 1, "n_assign", "must be an integer >= 1")
        need(isinstance(self.feedback, bool), "feedback", "must be true or false")
        need(isinstance(self.derive_bearing, bool), "derive_bearing", "must be true or false")
        need(self.multi_object in ("single", "product"), "multi_object", 'must be "single" or "product"')
        need(isinstance(self.tie_tol, (int, float)) and self.tie_tol >= 0, "tie_tol", "must be a number >= 0")

    @classmethod
    def names(cls) -> list[str]:
        return [f.name for f in fields(cls)]

    def updated(self, overrides: Mapping[str, Any] | None) -> "Params":
        """A copy with ``overrides`` applied; unknown names are an error naming them."""
        if not overrides:
            return self
        unknown = sorted(set(overrides) - set(self.names()))
        if unknown:
            raise ParamError(f"unknown parameter(s) {', '.join(unknown)}; known: {', '.join(self.names())}")
        clean = {}
        for k, v in overrides.items():
            default = getattr(self, k)
            if isinstance(default, float) and isinstance(v, int) and not isinstance(v, bool):
                v = float(v)
            clean[k] = v
        return replace(self, **clean)

    def as_dict(self) -> dict:
        return asdict(self)
