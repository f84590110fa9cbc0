"""Measuring the agent: the paper's scenarios, closed-loop evaluation, metrics and plots."""
