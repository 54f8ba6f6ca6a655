# What the simulator knows of the world and a real vehicle would not: the scenario's steps and checks use it.
# Key: tapearm/v1/<vehicle_id>/sim/ground_truth, every control tick, before sim/tick. Frame: world (ENU-like).

std_msgs/Header header                   # stamp: simulation time of the tick; frame_id: "world"
uint64 tick                              # the sim tick it belongs to

bool vehicle_on_ground                   # the vehicle stands on its legs, nearly still (true on a test stand)
bool has_payload                         # the world has a payload (else the payload fields are 0)
geometry_msgs/Point payload_position     # the payload's centre, m
geometry_msgs/Point payload_grasp_point  # where the gripper should close on it, m
bool payload_held                        # the gripper holds it (closed on it, nothing else supports it)
float64 arm_lowest_z_m                   # lowest height of the arm and its gripper above the ground, m
uint32 arm_ground_contacts               # contacts between the arm (with its gripper) and the ground
geometry_msgs/Pose arm_base              # pose of the arm base frame (m, unit quaternion x y z w)
uint32 vehicle_body_ground_contacts      # contacts between the ground and the vehicle other than its legs (hull, rotor arms, rotors)
float64 tape_contact_force_n              # largest normal force of a contact between a tape segment and the world, N
float64 arm_swing_deg                    # angle of the line arm base -> tip from the downward vertical, deg
bool has_vehicle                         # a vehicle flies in this world (else vehicle is the zero pose: a test stand)
geometry_msgs/Pose vehicle               # the vehicle's true pose: its centre of mass, m, and body to world (x y z w)
bool has_tape_side_contact               # the world touches one proximal tape segment alone (else the three below are 0)
float64 tape_contact_station_m           # that contact's distance from the arm base along the base's axis, m
float64 tape_contact_deflection_m        # the tape's centre line there, off the base's axis along the arm plane's x, m
float64 tape_contact_statics_n           # the force the tape's statics gives for that deflection (aerial_tapearm.arm.tape.side_contact_force_n), N
