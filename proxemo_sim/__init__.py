"""proxemo_sim: socially aware robot navigation in MuJoCo, after ProxEmo (Narayanan et al., IROS 2020).

Importing the package registers the Gymnasium environments (``proxemo_sim/SocialNav-v0`` and the
scenarios); see :mod:`proxemo_sim.envs.registration`.
"""

__version__ = "0.1.0"

import os as _os

# Off-screen rendering needs a GL backend chosen before mujoco is first imported; EGL works headless.
_os.environ.setdefault("MUJOCO_GL", "egl")

from proxemo_sim.envs.registration import register_envs as _register_envs

_register_envs()
