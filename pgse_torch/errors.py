"""Exceptions raised by pgse_torch.

Every error that comes from bad input names the file (or the mesh's name) and
the problem, so a labelling run can log it and go on.
"""

from __future__ import annotations

__all__ = ["PGSEError", "MeshError", "ShapeError", "SettingsError", "ResourceError"]


class PGSEError(Exception):
    """Base class of every error raised on purpose by pgse_torch."""


class MeshError(PGSEError, ValueError):
    """A mesh that cannot be used: unreadable, empty, broken beyond repair.

    ``str(err)`` reads ``"<name>: <problem>"``; ``err.name`` and ``err.problem``
    hold the two parts.
    """

    def __init__(self, name: str | None, problem: str):
        self.name = name or "<mesh>"
        self.problem = problem
        super().__init__(f"{self.name}: {problem}")

    def __reduce__(self):  # picklable across DataLoader / multiprocessing workers
        return (type(self), (self.name, self.problem))


class ShapeError(PGSEError, ValueError):
    """An array argument with the wrong shape, dtype or range."""


class SettingsError(PGSEError, ValueError):
    """Arguments that cannot work together (a hub that is the template itself, ...)."""


class ResourceError(PGSEError, MemoryError):
    """A computation that would not fit the memory budget or the machine."""
