# Position setpoint of the vehicle's centre of mass, with feedforwards (aerial_tapearm.control.flight.Setpoint).
# Key: tapearm/v1/<vehicle_id>/vehicle/setpoint. Frame: world, ENU-like (x east, y north, z up).

std_msgs/Header header                   # stamp: simulation time; frame_id: "world"
uint64 tick                              # lockstep tick (0 outside lockstep)
geometry_msgs/Point position             # m, world
float64 yaw_rad                          # heading of body x about world +z, rad
geometry_msgs/Vector3 velocity           # feedforward, m/s, world
geometry_msgs/Vector3 acceleration       # feedforward, m/s^2, world
bool motors_enabled                      # the motors may spin (false: zero thrust, the controller resets)
