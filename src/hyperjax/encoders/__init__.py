"""Task encoders: RL2's recurrent policy state and VariBAD's recurrent VAE."""
