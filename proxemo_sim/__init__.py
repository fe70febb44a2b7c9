"""proxemo_sim: socially aware robot navigation in MuJoCo, after ProxEmo (Narayanan et al., IROS 2020).

Importing the package registers the Gymnasium environments (``proxemo_sim/SocialNav-v4`` and the
scenarios); see :mod:`proxemo_sim.envs.registration`.
"""

__version__ = "0.1.0"

import os as _os
import sys as _sys

# Off-screen rendering needs a GL backend chosen before mujoco is first imported; EGL works headless.
_os.environ.setdefault("MUJOCO_GL", "egl")

from proxemo_sim import _moved
from proxemo_sim.envs.registration import register_envs as _register_envs

_register_envs()
_moved.install()


def _torch_on_one_thread_after_fork() -> None:
    """A forked child (a vector env's worker) whose parent already ran torch on OpenMP threads hangs at
    its first parallel torch op (the classifier): the thread pool did not come along. One thread needs
    no pool, and is what a worker should use beside its siblings anyway."""
    torch = _sys.modules.get("torch")
    if torch is not None:
        torch.set_num_threads(1)


_os.register_at_fork(after_in_child=_torch_on_one_thread_after_fork)
