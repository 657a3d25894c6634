# A probability distribution over the states of one level of the map, in the
# spirit of LCAS's DistributionStamped.
# level: "node" or "supernode" (or a higher level's name).
# semantic: true for P(s^G)/P(S^G) (scene fused in, docs/model.md section 9),
#   false for the plain HMM posterior P(s)/P(S).
# ids and probabilities are aligned, in map order, and sum to 1.
Header header
string level
bool semantic
string[] ids
float64[] probabilities
