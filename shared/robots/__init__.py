"""Robot model access: joint names, limits, poses and kinematics for the robots mimic drives."""
