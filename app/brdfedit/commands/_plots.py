"""``--plots DIR`` of the commands that draw figures: one check before the work, one write.

A missing DIR (and its missing parents) is created, but only once the work is done and
just before the files are written, so a failed run leaves no empty folder behind. The
figures go through :func:`brdfedit.fileio.write_files`: all of them or none.
"""

from __future__ import annotations

import contextlib
import logging
import os
from collections.abc import Iterable, Sequence
from pathlib import Path

from .. import fileio
from ..errors import InputError

__all__ = ["PlotFolder", "check_plots"]

log = logging.getLogger(__name__)


class PlotFolder:
    """The folder named by ``--plots`` and the file names to write there, checked.

    Parameters
    ----------
    folder
        The folder (it exists, or it and its missing parents are created by
        :meth:`write`).
    names
        File names in ``folder``, in the order written.
    force
        Whether existing files may be replaced (``--force``).
    option
        The option that named the folder, for messages.
    """

    def __init__(self, folder: Path, names: Sequence[str], force: bool, option: str) -> None:
        self.folder = folder
        self.names = list(names)
        self.force = force
        self.option = option

    @property
    def paths(self) -> list[Path]:
        """The files written, in order."""
        return [self.folder / name for name in self.names]

    def _make_folders(self) -> list[Path]:
        """Create the missing folders (outermost first); return those created."""
        missing: list[Path] = []
        current = self.folder
        while not os.path.lexists(current):
            missing.append(current)
            current = current.parent
        created: list[Path] = []
        try:
            for folder in reversed(missing):
                folder.mkdir()
                created.append(folder)
                log.info("created the --plots folder %s", folder)
        except OSError as exc:
            self._remove(created)
            reason = exc.strerror or type(exc).__name__
            raise InputError(
                f"{self.option} {self.folder}: cannot create the folder: {reason}"
            ) from None
        return created

    @staticmethod
    def _remove(created: Iterable[Path]) -> None:
        for folder in reversed(list(created)):
            with contextlib.suppress(OSError):  # not empty: someone else wrote there
                folder.rmdir()

    def write(self, writers: Sequence[fileio.Writer]) -> list[Path]:
        """Write every file (``writers`` in the order of :attr:`names`), all or none;
        return :attr:`paths` (as named: a symlink to a regular file writes that file).

        Raises
        ------
        InputError
            A file cannot be written (nothing is left behind, not even a folder this
            call created).
        """
        created = self._make_folders()
        try:
            fileio.write_files(
                list(zip(self.paths, writers, strict=True)), self.force, option=self.option
            )
        except BaseException:
            self._remove(created)
            raise
        return self.paths


def check_plots(
    text: str, names: Sequence[str], force: bool, option: str = "--plots"
) -> PlotFolder:
    """Check ``--plots DIR`` and the files to write into it, before any work.

    An existing DIR has each file checked by :func:`brdfedit.fileio.check_target` (the
    one overwrite rule: an existing file only with ``force``, never a symlink to
    something that is not a regular file). A missing DIR needs an existing folder above
    it that can be written to.

    Raises
    ------
    InputError
        One line naming the option and the folder or file at fault.
    """
    folder = Path(text)
    label = f"{option} {text}"
    if os.path.lexists(folder):
        if not folder.is_dir():
            raise InputError(f"{label}: is not a folder")
        for name in names:
            fileio.check_target(folder / name, force, option=option)
        return PlotFolder(folder, names, force, option)
    above = folder.parent
    while not os.path.lexists(above):
        above = above.parent
    if not above.is_dir():
        raise InputError(f"{label}: {above} is not a folder")
    if not os.access(above, os.W_OK | os.X_OK):
        raise InputError(f"{label}: cannot create the folder: {above} is not writable")
    return PlotFolder(folder, names, force, option)
