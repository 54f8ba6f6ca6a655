"""The arm itself: its spec, kinematics, workspace and tape mechanics. Imports neither MuJoCo nor Zenoh."""
