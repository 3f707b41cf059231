"""The exception family of vcs.

Every error vcs raises derives from :class:`VcsError`, so ``except vcs.VcsError`` catches them
all. Errors caused by the caller's input also derive from :class:`ValueError`, so code written
against scikit-learn's conventions (``except ValueError``) keeps working.
"""

from __future__ import annotations

from sklearn.exceptions import NotFittedError as SklearnNotFittedError

__all__ = [
    "VcsError",
    "InputError",
    "InputTypeError",
    "DisconnectedGraphError",
    "FileFormatError",
    "NotFittedError",
    "PlanningError",
    "KernelError",
]


class VcsError(Exception):
    """Root of all vcs exceptions."""


class InputError(VcsError, ValueError):
    """An argument has the wrong shape, dtype, size or non-finite values."""


class InputTypeError(InputError, TypeError):
    """An argument is of a type that cannot be used at all (sparse matrices, objects)."""


class DisconnectedGraphError(VcsError, ValueError):
    """The neighbourhood graph has several connected components.

    Attributes
    ----------
    component_sizes : list[int]
        Number of nodes in each component, largest first.
    """

    def __init__(self, message: str, component_sizes: list[int] | None = None) -> None:
        super().__init__(message)
        self.component_sizes = list(component_sizes or [])


class FileFormatError(VcsError, ValueError):
    """A file is truncated, corrupt, of another version, or not a vcs file at all."""


class NotFittedError(VcsError, SklearnNotFittedError):
    """A model was used before it was fitted or trained.

    Also a :class:`sklearn.exceptions.NotFittedError` (hence a ValueError and an
    AttributeError), so scikit-learn's tooling recognises it.
    """


class PlanningError(VcsError):
    """No plan could be made: start or goal in collision, outside the sighted space, or cut off."""


class KernelError(VcsError, RuntimeError):
    """A Rust kernel failed in a way the input checks did not foresee (for example an eigen
    solver that did not converge)."""
