"""The planar locomotion bodies beside the hopper: HalfCheetah-v5 and Walker2d-v5."""
