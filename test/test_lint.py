"""ruff finds nothing in the system tests and the benchmarks (each package has its own check)."""

from pathlib import Path

from quad_common import lint

ROOT = Path(__file__).resolve().parents[1]


def test_ruff_finds_nothing_in_the_system_tests_and_benchmarks():
    assert lint.findings(ROOT / 'test') == ''
    assert lint.findings(ROOT / 'bench') == ''
