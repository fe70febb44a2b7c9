"""Policies that drive the Jackal through the environments: the Dynamic Window planner, the greedy
baseline and the scripted policies behind one stable-baselines3 style ``predict``."""
