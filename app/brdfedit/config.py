"""Where the datasets and the cache live.

The datasets folder is, in this order: the one given with :func:`set_datasets_dir`
(the ``--datasets`` option), ``$BRDFEDIT_DATASETS``, ``datasets/`` in the user data
folder (platformdirs, e.g. ``~/.local/share/brdfedit/datasets``), and
``../shared/datasets`` beside a source checkout (found from this file's location when
run from one, and from the current directory). None of this depends on where the
package is installed. Derived artefacts go to the user cache directory (platformdirs),
overridable with ``BRDFEDIT_CACHE``.
"""

from __future__ import annotations

import logging
import os
from pathlib import Path

import platformdirs

from .errors import CacheError, DatasetError

__all__ = [
    "CACHE_ENV",
    "DATASETS_ENV",
    "cache_dir",
    "datasets_dir",
    "merl_nbrdf_dir",
    "serrano_dir",
    "set_cache_dir",
    "set_datasets_dir",
    "user_datasets_dir",
]

#: Environment variables naming the datasets and cache folders.
DATASETS_ENV = "BRDFEDIT_DATASETS"
CACHE_ENV = "BRDFEDIT_CACHE"
_CHECKOUT_DATASETS = Path("..") / "shared" / "datasets"
_log = logging.getLogger(__name__)

_datasets_override: Path | None = None
_cache_override: Path | None = None


def set_datasets_dir(path: str | os.PathLike[str] | None) -> None:
    """Use ``path`` as the datasets folder for this process (``None`` resets)."""
    global _datasets_override
    _datasets_override = Path(path) if path is not None else None


def set_cache_dir(path: str | os.PathLike[str] | None) -> None:
    """Use ``path`` as the cache folder for this process (``None`` resets)."""
    global _cache_override
    _cache_override = Path(path) if path is not None else None


def user_datasets_dir() -> Path:
    """``datasets/`` in the user data folder (platformdirs); it may not exist."""
    return Path(platformdirs.user_data_dir("brdfedit", appauthor=False)) / "datasets"


def _checkout_roots() -> list[Path]:
    """Source checkouts this process runs from: the tree holding this file (when it is
    a checkout, not an installed copy) and the current directory or a parent of it."""
    roots: list[Path] = []
    source_root = Path(__file__).resolve().parents[2]
    if (source_root / "pyproject.toml").is_file() and (source_root / "app").is_dir():
        roots.append(source_root)
    cwd = Path.cwd().resolve()
    for folder in (cwd, *cwd.parents):
        if (folder / "pyproject.toml").is_file() and (folder / "app" / "brdfedit").is_dir():
            roots.append(folder)
            break
    else:
        roots.append(cwd)  # e.g. a folder beside ../shared
    return roots


def _candidates() -> list[Path]:
    """Where to look when neither the option nor the environment names a folder."""
    found = [user_datasets_dir()]
    for root in _checkout_roots():
        candidate = (root / _CHECKOUT_DATASETS).resolve()
        if candidate not in found:
            found.append(candidate)
    return found


def datasets_dir() -> Path:
    """The datasets folder (see the module docstring for the search order).

    Raises
    ------
    DatasetError
        If the folder given does not exist, or none is found.
    """
    if _datasets_override is not None:
        chosen, how = _datasets_override, "--datasets"
    elif os.environ.get(DATASETS_ENV):
        chosen, how = Path(os.environ[DATASETS_ENV]), DATASETS_ENV
    else:
        candidates = _candidates()
        for candidate in candidates:
            if candidate.is_dir():
                _log.debug("datasets folder: %s", candidate)
                return candidate
        raise DatasetError(
            f"datasets folder not found (looked in {', '.join(map(str, candidates))}): "
            f"set {DATASETS_ENV} to the folder holding merl_nbrdf/ and serrano2016/ "
            "(see `brdfedit datasets check`)"
        )
    if not chosen.is_dir() and os.path.lexists(chosen):
        raise DatasetError(
            f"{chosen}: datasets folder is {_what_is(chosen)}, not a folder (given by {how})"
        )
    if not chosen.is_dir():
        raise DatasetError(
            f"{chosen}: datasets folder not found (given by {how}; "
            f"set {DATASETS_ENV} or --datasets to the folder holding merl_nbrdf/ and serrano2016/)"
        )
    return chosen


def merl_nbrdf_dir() -> Path:
    """The folder of the 100 neural-BRDF encodings (``merl_nbrdf``)."""
    path = datasets_dir() / "merl_nbrdf"
    if not path.is_dir():
        raise DatasetError(f"{path}: folder not found in the datasets folder")
    return path


def serrano_dir(datasets: str | os.PathLike[str] | None = None) -> Path:
    """The folder of the paper's released study data (``serrano2016``).

    Parameters
    ----------
    datasets
        A datasets folder to use instead of :func:`datasets_dir`.
    """
    path = (datasets_dir() if datasets is None else Path(datasets)) / "serrano2016"
    if not path.is_dir():
        raise DatasetError(f"{path}: folder not found in the datasets folder")
    return path


def _what_is(path: Path) -> str:
    """What is at ``path`` where a folder was wanted: "a file", "a dangling symlink",
    "a symlink loop", "a FIFO", ... (a dangling link was called "a file")."""
    import errno
    import stat

    try:
        mode = path.stat().st_mode
    except OSError as exc:
        return "a symlink loop" if exc.errno == errno.ELOOP else "a dangling symlink"
    if stat.S_ISREG(mode):
        return "a file"
    if stat.S_ISFIFO(mode):
        return "a FIFO"
    if stat.S_ISSOCK(mode):
        return "a socket"
    if stat.S_ISCHR(mode) or stat.S_ISBLK(mode):
        return "a device"
    return "not a folder"


def cache_dir() -> Path:
    """The cache folder for derived artefacts (created if missing).

    Raises
    ------
    CacheError
        If it is a file, lies under a file, cannot be made, or is not writable.
    """
    if _cache_override is not None:
        path = _cache_override
    elif os.environ.get(CACHE_ENV):
        path = Path(os.environ[CACHE_ENV])
    else:
        path = Path(platformdirs.user_cache_dir("brdfedit", appauthor=False))
    try:
        path.mkdir(parents=True, exist_ok=True)
    except FileExistsError:
        raise CacheError(
            f"{path}: cache folder is {_what_is(path)} (set BRDFEDIT_CACHE or --cache)"
        ) from None
    except NotADirectoryError:
        raise CacheError(
            f"{path}: cache folder is under a file (set BRDFEDIT_CACHE or --cache)"
        ) from None
    except OSError as exc:
        raise CacheError(
            f"{path}: cannot make the cache folder: {exc.strerror or exc} "
            "(set BRDFEDIT_CACHE or --cache)"
        ) from None
    if not os.access(path, os.W_OK | os.X_OK):
        raise CacheError(f"{path}: cache folder is not writable (set BRDFEDIT_CACHE or --cache)")
    return path
