"""PPO pieces: GAE, the clipped losses, running normalisation, action distributions."""
