# What an arm backend measures (aerial_tapearm.arm.backend.ArmMeasurement), from the simulator or the
# hardware to the arm driver. Key: tapearm/v1/<vehicle_id>/arm/measurement.

std_msgs/Header header     # stamp: backend time of the measurement (simulation time in simulation)
uint64 tick                # lockstep tick (0 outside lockstep)

float64 l1_m               # link lengths, m (drive encoders)
float64 l2_m
float64 theta_rad          # bend angle at the pinch, rad
float64 l1_rate_m_s
float64 l2_rate_m_s
float64 theta_rate_rad_s
float64 cable_left_m       # cable lengths, m
float64 cable_right_m
float64 cable_left_tension_n   # cable tensions, N (>= 0)
float64 cable_right_tension_n
bool gripper_closed
bool gripper_holding       # an object is sensed between the fingers
string[] faults            # backend faults (motor_overcurrent, link_lost, ...)
