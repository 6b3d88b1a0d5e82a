"""Errors of the wrench-capability package."""

from __future__ import annotations


class WrenchInputError(ValueError):
    """Bad input to a wrench-capability function (one-line reason naming the value)."""
