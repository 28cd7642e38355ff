"""The synthetic-scenario fixtures live in tests/conftest.py (shared with other folders)."""

from tests.conftest import EMPTY, TINY, write_json

__all__ = ["EMPTY", "TINY", "write_json"]
