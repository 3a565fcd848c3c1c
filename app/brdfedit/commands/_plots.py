"""``--plots DIR`` of the commands that draw figures: one check before the work, one write.

A missing DIR (and its missing parents) is created, but only once the work is done and
just before the files are written, so a failed run leaves no empty folder behind. The
figures go through :func:`brdfedit.fileio.write_files`: all of them or none.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from pathlib import Path

from .. import fileio

__all__ = ["PlotFolder", "check_plots"]

log = logging.getLogger(__name__)


class PlotFolder:
    """The folder named by ``--plots`` and the file names to write there, checked.

    Parameters
    ----------
    folder
        The folder (it exists, or :meth:`write` creates it and its missing parents).
    names
        File names in ``folder``, in the order written.
    force
        Whether existing files may be replaced (``--force``).
    option
        The option that named the folder, for messages.
    missing
        The folders to create, outermost first (:func:`brdfedit.fileio.missing_folders`).
    """

    def __init__(
        self,
        folder: Path,
        names: Sequence[str],
        force: bool,
        option: str,
        missing: Sequence[Path] = (),
    ) -> None:
        self.folder = folder
        self.names = list(names)
        self.force = force
        self.option = option
        self.missing = list(missing)

    @property
    def paths(self) -> list[Path]:
        """The files written, in order."""
        return [self.folder / name for name in self.names]

    def write(self, writers: Sequence[fileio.Writer]) -> list[Path]:
        """Write every file (``writers`` in the order of :attr:`names`), all or none;
        return :attr:`paths` (as named: a symlink to a regular file writes that file).

        Raises
        ------
        InputError
            A file cannot be written (nothing is left behind, not even a folder this
            call created).
        """
        fileio.write_files(
            list(zip(self.paths, writers, strict=True)),
            self.force,
            option=self.option,
            folders=self.missing,
        )
        return self.paths


def check_plots(
    text: str, names: Sequence[str], force: bool, option: str = "--plots"
) -> PlotFolder:
    """Check ``--plots DIR`` and the files to write into it, before any work.

    An existing DIR has each file checked by :func:`brdfedit.fileio.check_target` (the
    one overwrite rule: an existing file only with ``force``, never a symlink to
    something that is not a regular file). A missing DIR needs an existing folder above
    it that can be written to (:func:`brdfedit.fileio.missing_folders`).

    Raises
    ------
    InputError
        One line naming the option and the folder or file at fault.
    """
    folder = Path(text)
    missing = fileio.missing_folders(folder, option=option)
    if not missing:  # files in a folder still to be made cannot exist yet
        for name in names:
            fileio.check_target(folder / name, force, option=option)
    return PlotFolder(folder, names, force, option, missing)
