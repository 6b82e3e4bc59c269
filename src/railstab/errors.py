"""One exception hierarchy for bad models and bad requests.

Every error a user can cause derives from :class:`RailstabError`; the command
line turns these into a message on standard error and exit status 2.
"""

from __future__ import annotations

__all__ = ["RailstabError", "ModelError", "RequestError", "RailstabWarning"]


class RailstabError(Exception):
    """Base class of every error caused by input (a model file or a request)."""


class ModelError(RailstabError):
    """A model file, or an override applied to it, is not valid.

    Parameters
    ----------
    message : str
        What was expected and what was found.
    source : str, optional
        The model file (or ``"--set"`` for a command-line override).
    key : str, optional
        The key path in the model, e.g. ``connections[primary-1L].stiffness.x``.
    """

    def __init__(self, message: str, source: str | None = None, key: str | None = None):
        self.message = message
        self.source = source
        self.key = key
        super().__init__(str(self))

    def __str__(self) -> str:  # "file: key: message"
        parts = [p for p in (self.source, self.key) if p]
        return ": ".join(parts + [self.message])


class RequestError(RailstabError):
    """A request (command-line option or API argument) that cannot be served."""


class RailstabWarning(UserWarning):
    """Something was changed or doubted on the user's behalf (e.g. redundant constraints dropped)."""
