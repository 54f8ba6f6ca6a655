"""MuJoCo simulation of the arm: MJCF generation, scenes and the physics wrapper."""
