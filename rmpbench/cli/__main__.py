"""``python -m rmpbench.cli ...``: the ``rmpbench`` command."""

import sys

from rmpbench.cli import main

sys.exit(main())
