# The simulator's lockstep tick. Key: tapearm/v1/<vehicle_id>/sim/tick.
# Sent after every output for this tick (odometry, wrench, arm measurement, clock) on the same priority,
# so a node that receives tick N already holds the state at stamp.

uint8 MODE_LOCKSTEP=0      # the sim steps only when every awaited node has acked this tick
uint8 MODE_REALTIME=1      # the sim steps on the wall clock; acks only measure latency (hardware in the loop)

std_msgs/Header header     # stamp: simulation time of this tick's state; frame_id: ""
uint64 tick                # starts at 1, +1 per step
float64 dt_s               # the step the sim takes after this tick, s
float64 control_dt_s       # period of the control ticks (those that await the arm and the mission), s; a
                           # flying vehicle's sim ticks at its rate-loop period, dt_s, and only every
                           # control_dt_s / dt_s-th tick awaits more than the vehicle
uint8 mode
string[] awaited           # node ids whose ack the sim waits for
