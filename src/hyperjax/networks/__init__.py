"""Policy networks: the base MLP, the standard architecture, hypernetworks and FiLM."""
