"""Experiment tasks (square drawing, wood planing) on a task-free robot, hand and loop."""
