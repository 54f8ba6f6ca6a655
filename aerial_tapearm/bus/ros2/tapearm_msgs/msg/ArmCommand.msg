# A command to the arm driver (aerial_tapearm.arm.driver.ArmDriver). Key: tapearm/v1/<vehicle_id>/arm/command.
# The mode says which fields are read; the others are ignored (send 0).
# Frames: the arm plane (x across, y along the undeflected arm, away from the base), as frames.py defines it.

uint8 MODE_JOINT=0      # move to (l1_m, l2_m, theta_rad), taking at least duration_s (0: as fast as allowed)
uint8 MODE_TASK=1       # move the tool point to (x_m, y_m); l1_m / theta_rad used when use_l1 / use_theta
uint8 MODE_RATES=2      # follow (l1_rate_m_s, l2_rate_m_s, theta_rate_rad_s)
uint8 MODE_GRAB=3       # close the gripper
uint8 MODE_RELEASE=4    # open the gripper
uint8 MODE_STOW=5       # move to the stowed configuration
uint8 MODE_HOLD=6       # hold the current reference
uint8 MODE_KEEPALIVE=7  # refresh the command watchdog, change nothing

std_msgs/Header header  # stamp: simulation (or vehicle) time of the command; frame_id: "arm_plane"
uint64 tick             # lockstep tick this command answers (0 outside lockstep)
uint32 tick_index       # lockstep: its place among the commands tagged with this tick, from 0
uint32 tick_count       # lockstep: how many commands carry this tick (the arm node waits for all); 0 or 1 outside
uint8 mode

float64 l1_m            # proximal length, m (MODE_JOINT; MODE_TASK when use_l1)
float64 l2_m            # distal length, m (MODE_JOINT)
float64 theta_rad       # bend angle at the pinch, rad (MODE_JOINT; MODE_TASK when use_theta)
float64 duration_s      # MODE_JOINT: take at least this long, s; 0: as fast as the limits allow

float64 x_m             # MODE_TASK: tool-point target across the arm plane, m
float64 y_m             # MODE_TASK: tool-point target along the arm plane, m
bool use_l1             # MODE_TASK: hold l1_m (theta follows)
bool use_theta          # MODE_TASK: hold theta_rad (l1 follows)

float64 l1_rate_m_s     # MODE_RATES, m/s
float64 l2_rate_m_s     # MODE_RATES, m/s
float64 theta_rate_rad_s  # MODE_RATES, rad/s
