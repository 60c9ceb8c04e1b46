"""carlatune: online tuning of controller parameters with continuous action learning automata."""

from carlatune._version import __version__

__all__ = ["__version__"]
