"""Learned navigation agents: training with stable-baselines3, and saving them in safe formats."""
