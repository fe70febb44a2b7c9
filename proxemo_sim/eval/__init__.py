"""Evaluation: social-navigation metrics with the peers' definitions, and episode runners."""
