"""``python -m rmpbench.fidelity [--quick]`` (see :func:`rmpbench.fidelity.cli.main`)."""

from rmpbench.fidelity.cli import main

raise SystemExit(main())
