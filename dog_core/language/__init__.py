"""Goals from words: a language model turns a sentence into a goal spec, which the goal parser
checks (the paper's "Formulating goal functions with LLMs", done the safe way).

The model answers in the project's goal grammar; its answer is data, parsed by
`dog_core.goals.parse_goal` and the world's `check_goal`, never executed. A refused answer goes
back to the model with the parser's error for at most `MAX_REPAIRS` rounds.
"""

from dog_core.language.client import ChatClient, EndpointConfig
from dog_core.language.translate import MAX_REPAIRS, TextGoal, goal_from_text

__all__ = ["ChatClient", "EndpointConfig", "MAX_REPAIRS", "TextGoal", "goal_from_text"]
