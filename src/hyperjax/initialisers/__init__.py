"""Initialisers: the base network's own `f` (normc, orthogonal, kaiming) and the hypernetwork
schemes of the paper, each a pure transform of a parameter pytree."""
