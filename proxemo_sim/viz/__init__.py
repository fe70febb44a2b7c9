"""Rerun recordings of episodes: the logger (``rerun_logger``), the layout (``blueprint``), one
recorded episode (``episode``) and the ``record`` command (``commands``)."""
