"""ruff on a package's source, for the ``test_lint.py`` of every package (``colcon test``).

The rules are the repository's ``ruff.toml`` (pycodestyle and pyflakes,
99 columns), which ruff finds above the package.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path


def findings(package_dir: Path) -> str:
    """What ruff finds in ``package_dir`` (module, tests, setup.py); '' if nothing."""
    done = subprocess.run([sys.executable, '-m', 'ruff', 'check', '--no-cache',
                           '--output-format', 'concise', str(package_dir)],
                          capture_output=True, text=True, timeout=120)
    if done.returncode not in (0, 1):
        raise RuntimeError(f'ruff failed (exit {done.returncode}): {done.stderr.strip()}')
    return done.stdout.strip() if done.returncode else ''
