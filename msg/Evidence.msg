# External evidence over the entities of one level of the map, from another
# system (docs/model.md section 13): fused into P(s^G) at localization_node's
# next filter step, like scene evidence (Eq. 5 at its level, Eq. 6 to the nodes).
# level: "node" (or "0"), "supernode" (or "room", "1"), or a level name / index
#   of the map's levels above.
# ids: entity ids of that level; empty = likelihoods are in map order, one per
#   entity.
# likelihoods: P(evidence | entity) up to a common factor (only ratios matter),
#   finite and >= 0.
# default_likelihood: the likelihood of the entities not listed in ids (0 says
#   "not there"; use 1 with ids listing only the entities the evidence favours
#   or disfavours). Ignored when ids is empty.
Header header
string level
string[] ids
float64[] likelihoods
float64 default_likelihood
