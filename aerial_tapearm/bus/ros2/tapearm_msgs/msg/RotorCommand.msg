# Thrust command of each rotor, from the vehicle controller (or the MAVLink bridge, from the autopilot's
# actuator outputs) to the simulator. Key: tapearm/v1/<vehicle_id>/vehicle/actuators.

std_msgs/Header header     # stamp: time of the state the command answers
uint64 tick                # lockstep tick it answers (0 outside lockstep)
float64[] thrust_n         # per rotor, N, in the vehicle spec's rotor order
