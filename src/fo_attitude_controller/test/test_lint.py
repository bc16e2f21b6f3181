"""ruff finds nothing in this package (the repository's ruff.toml: pycodestyle, pyflakes)."""

from pathlib import Path

from quad_common import lint


def test_ruff_finds_nothing():
    assert lint.findings(Path(__file__).resolve().parents[1]) == ''
