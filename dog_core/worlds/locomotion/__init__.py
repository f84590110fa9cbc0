"""The planar locomotion bodies: Hopper-v5, HalfCheetah-v5 and Walker2d-v5 (one world family)."""
