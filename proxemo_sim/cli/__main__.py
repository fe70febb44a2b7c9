"""``python -m proxemo_sim.cli``: the same as the ``proxemo-sim`` command."""

import sys

from proxemo_sim.cli import main

sys.exit(main())
