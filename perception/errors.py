"""Errors perception raises for inputs it cannot analyse.

They subclass ValueError so callers that only care about "bad input" can catch one thing, and
every message names what was wrong and what to do about it.
"""


class PerceptionError(ValueError):
    """An image or configuration perception cannot work with."""


class NoClothError(PerceptionError):
    """Segmentation found no cloth: nothing to analyse, the coverage is zero."""
