"""``python -m cspace_planner.cli``: the ``cspace-plan`` command."""

import sys

from .main import main

sys.exit(main())
