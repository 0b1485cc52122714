"""Certified time-parameterised trajectories (paths, inverse kinematics, toppra)."""
