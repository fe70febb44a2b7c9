"""The observation schema of the SocialNav environments: which observations there are and the columns of
the ``pedestrians`` table (units and frames in ``SocialNavEnv``'s docstring). Policies and agents that read
observations import these names from here."""

OBSERVATION_KEYS = ("lidar", "goal", "velocity", "costmap", "pedestrians")

PEDESTRIAN_FIELDS = ("x", "y", "vx", "vy", "p_happy", "p_sad", "p_angry", "p_neutral", "g0", "g1", "g2", "g3",
                     "comfort", "beam_start", "beam_end", "dh_spread", "valid")
"""Columns of the env's ``pedestrians`` observation (K, 17), robot frame, one row per tracked person."""
