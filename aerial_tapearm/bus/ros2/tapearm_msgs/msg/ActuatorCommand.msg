# Actuator setpoints for one control tick (aerial_tapearm.arm.backend.ActuatorCommand), from the arm
# driver to a bus-backed arm backend (the simulator, or hardware). Key: tapearm/v1/<vehicle_id>/arm/actuators.

std_msgs/Header header     # stamp: time of the measurement the command answers
uint64 tick                # lockstep tick it answers (0 outside lockstep)

float64 q1_m               # tape growth since the initial configuration (extension drive), m
float64 q2_m               # node travel along the tape since the initial configuration, m (towards the tip +)
float64 cable_left_m       # left cable length, base to tip anchor, m
float64 cable_right_m      # right cable length, m
bool gripper_closed

float64 q1_rate_m_s        # velocity feedforward, m/s
float64 q2_rate_m_s
float64 cable_left_rate_m_s
float64 cable_right_rate_m_s
