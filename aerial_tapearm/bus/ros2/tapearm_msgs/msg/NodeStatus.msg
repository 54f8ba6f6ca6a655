# A node's health: per key it subscribes to, what arrived and what was dropped (and why).
# Key: tapearm/v1/<vehicle_id>/status/<node_id>. Parallel arrays, one entry per key.

std_msgs/Header header     # stamp: the node's simulation time (wall time outside a simulation)
string node_id
uint64 tick                # last tick the node handled (0 outside lockstep)
string[] keys
uint64[] received          # samples that arrived
uint64[] accepted          # decoded and handed on
uint64[] malformed         # not decodable (truncated, trailing bytes, bad encapsulation, bad enum)
uint64[] wrong_type        # decodable, but not the type the key carries
uint64[] non_finite        # a NaN or infinite float
uint64[] callback_errors   # the node's own handler raised
