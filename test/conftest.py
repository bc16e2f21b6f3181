"""System tests: they start real node processes of the built workspace."""

from quad_common.pytest_fixtures import lease  # noqa: F401
