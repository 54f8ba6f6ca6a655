# The simulator's lockstep tick. Key: tapearm/v1/<vehicle_id>/sim/tick.
# Sent after every output for this tick (odometry, wrench, arm measurement, clock) on the same priority,
# so a node that receives tick N already holds the state at stamp.

uint8 MODE_LOCKSTEP=0      # the sim steps only when every awaited node has acked this tick
uint8 MODE_REALTIME=1      # the sim steps on the wall clock; acks only measure latency (hardware in the loop)

std_msgs/Header header     # stamp: simulation time of this tick's state; frame_id: ""
uint64 tick                # starts at 1, +1 per step
float64 dt_s               # the step the sim takes after this tick, s
uint8 mode
string[] awaited           # node ids whose ack the sim waits for
