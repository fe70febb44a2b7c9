"""Test-wide set-up: headless rendering must be chosen before anything imports mujoco, and the property
tests' examples.

Hypothesis draws new examples on every run unless told otherwise, and a clean clone has no example database,
so a CI run could fail on an input no earlier run tried (session 12's did). The default profile, ``gate``, is
derandomised: every run, on every machine, tries the same examples. ``HYPOTHESIS_PROFILE=explore`` draws fresh
ones for the tests that do not fix ``derandomize`` in their own settings (the crowd's and the hostile-file fuzz
do), and a failure prints its example and a ``@reproduce_failure`` blob; add what it finds as a named example.
"""

import os

from hypothesis import settings

os.environ.setdefault("MUJOCO_GL", "egl")

settings.register_profile("gate", derandomize=True, database=None, print_blob=True)
settings.register_profile("explore", derandomize=False, print_blob=True)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "gate"))
