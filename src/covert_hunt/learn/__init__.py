"""Training code (torch): the DDPG evader here; AMADP and the baselines join it."""
