"""hyperjax: hypernetwork policies for meta-RL (Beck et al., CoRL 2022) as one jitted JAX trainer."""

__version__ = "0.1.0"
