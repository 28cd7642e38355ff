"""The scenario schema's error type and range check, shared by the modules of its sections."""

from __future__ import annotations

__all__ = ["ScenarioError", "check_in"]


class ScenarioError(ValueError):
    """A scenario file is malformed; the message names the file and the key."""


def check_in(value: float, lo: float, hi: float, key: str) -> None:
    """Raise :class:`ScenarioError` naming ``key`` unless ``lo <= value <= hi``."""
    if not lo <= value <= hi:
        raise ScenarioError(f"{key}: expected a value in [{lo}, {hi}], got {value!r}")
