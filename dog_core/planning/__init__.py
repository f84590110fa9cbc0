"""Planning: sampling plans from the diffusion model (guided sampling and the agent come later)."""
