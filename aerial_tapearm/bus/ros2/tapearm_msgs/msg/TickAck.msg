# A node's reply to a tick: every command it has for tick N is already published (on the same priority).
# Key: tapearm/v1/<vehicle_id>/sim/ack/<node_id>.

std_msgs/Header header     # stamp: the tick's simulation time
uint64 tick                # the tick answered
string node_id
float64 compute_s          # wall time the node spent between receiving the tick and acking it, s
