"""Training the planner and the executor."""
