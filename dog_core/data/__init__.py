"""Offline data: D4RL-style generation, Minari storage, and the planner/executor samples."""
