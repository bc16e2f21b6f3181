"""``run_scenario``'s entry point: the fork server first, then the orchestrator.

Importing :mod:`quad_sim.orchestrator` (numpy, the offline engine for the
validation, the analysis) costs about 0.7 CPU-s, and the fork server's
preload, which every node process of the run waits for, about 1.4
(:mod:`quad_sim.forkserver`). Started before that import, the server's
preload and the orchestrator's own start-up overlap on two cores instead of
following each other. The command itself is :func:`quad_sim.orchestrator.main`.
"""

from __future__ import annotations

import sys
from typing import Optional


def main(argv: Optional[list[str]] = None) -> int:
    """Entry point of ``run_scenario``."""
    from quad_sim.forkserver import NodeLauncher
    with NodeLauncher(sys.stdout) as launcher:
        from quad_sim import orchestrator
        return orchestrator.main(argv, launcher=launcher)


if __name__ == '__main__':
    sys.exit(main())
