"""Networks and their checkpoints: temporal U-Net, diffusion, normaliser, executor."""
