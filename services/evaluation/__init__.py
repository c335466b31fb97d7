"""Evaluation: how alike the robot and the person are (seed 2 §6-7 similarity, joint error table)."""
