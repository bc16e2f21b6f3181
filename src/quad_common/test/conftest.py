"""Fixtures of quad_common's tests."""

from quad_common.pytest_fixtures import lease  # noqa: F401
