"""Exceptions raised for bad input.

Every error the user can cause derives from :class:`BrdfEditError`; the command line
prints its message as a single line and exits with status 2.
"""

from __future__ import annotations

import os

__all__ = ["BrdfEditError", "CacheError", "DatasetError", "InputError", "MerlFormatError"]


class BrdfEditError(Exception):
    """Base class of all errors caused by input (files, arguments, data)."""


class InputError(BrdfEditError, ValueError):
    """An argument or value is out of its allowed range."""


class DatasetError(BrdfEditError):
    """The datasets folder (``../shared/datasets``) is missing or incomplete."""


class CacheError(BrdfEditError):
    """The cache folder (``BRDFEDIT_CACHE``) cannot be used."""


class MerlFormatError(BrdfEditError):
    """A file is not a valid MERL BRDF binary.

    Parameters
    ----------
    path
        The file that was read.
    what
        What is wrong, e.g. ``"file size"``.
    expected
        What was expected.
    found
        What was found.
    """

    def __init__(
        self, path: str | os.PathLike[str], what: str, expected: object, found: object
    ) -> None:
        self.path = os.fspath(path)
        self.what = what
        self.expected = expected
        self.found = found
        super().__init__(f"{self.path}: bad {what}: expected {expected}, found {found}")
