"""Goal energies: terms, the weighted Goal, and the text spec shared by the CLI and the UI."""

from dog_core.goals.goal import Goal, parse_goal

__all__ = ["Goal", "parse_goal"]
