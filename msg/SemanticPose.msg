# The robot's semantic pose at one step: MAP estimates with semantics.
# node/p_node: MAP node of P(s^G) and its probability.
# supernode/p_supernode: MAP supernode of P(S^G) and its probability.
# scene_label: the supernode's scene label ("" while it has none).
# entropy: Shannon entropy (nats) of the node distribution P(s^G).
# tie: two or more states within 1e-9 of the maximum at either level.
# lost: the filter step was refused and the filter reset to uniform.
# step: index of the filter step this pose is from (one step per view of an
#   object, so several images in a row carry the same step).
Header header
string node
string supernode
string scene_label
float64 p_node
float64 p_supernode
float64 entropy
bool tie
bool lost
int32 step
