"""DOG: Diffusion for Open-ended Goals, the library behind the playground.

`dog_core` holds the worlds (envs), the offline data, and (in later issues) the diffusion planner,
goal energies and the closed-loop agent. It never imports the playground.
"""

__version__ = "0.1.0"
