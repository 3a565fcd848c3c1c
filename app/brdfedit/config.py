"""Where the datasets and the cache live.

The datasets default to ``../shared/datasets`` beside the repository (or beside the
current directory), can be set with the environment variable ``BRDFEDIT_DATASETS`` or
with :func:`set_datasets_dir` (the ``--datasets`` option). Derived artefacts go to the
user cache directory (platformdirs), overridable with ``BRDFEDIT_CACHE``.
"""

from __future__ import annotations

import os
from pathlib import Path

import platformdirs

from .errors import CacheError, DatasetError

__all__ = [
    "cache_dir",
    "datasets_dir",
    "merl_nbrdf_dir",
    "serrano_dir",
    "set_cache_dir",
    "set_datasets_dir",
]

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


def _candidates() -> list[Path]:
    repo_root = Path(__file__).resolve().parents[2]
    return [repo_root.parent / "shared" / "datasets", Path.cwd().parent / "shared" / "datasets"]


def datasets_dir() -> Path:
    """The datasets folder.

    Raises
    ------
    DatasetError
        If the folder does not exist.
    """
    if _datasets_override is not None:
        chosen = _datasets_override
    elif os.environ.get("BRDFEDIT_DATASETS"):
        chosen = Path(os.environ["BRDFEDIT_DATASETS"])
    else:
        for candidate in _candidates():
            if candidate.is_dir():
                return candidate
        chosen = _candidates()[0]
    if not chosen.is_dir():
        raise DatasetError(
            f"{chosen}: datasets folder not found (set BRDFEDIT_DATASETS or --datasets)"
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


def cache_dir() -> Path:
    """The cache folder for derived artefacts (created if missing).

    Raises
    ------
    CacheError
        If it is a file, lies under a file, cannot be made, or is not writable.
    """
    if _cache_override is not None:
        path = _cache_override
    elif os.environ.get("BRDFEDIT_CACHE"):
        path = Path(os.environ["BRDFEDIT_CACHE"])
    else:
        path = Path(platformdirs.user_cache_dir("brdfedit", appauthor=False))
    try:
        path.mkdir(parents=True, exist_ok=True)
    except FileExistsError:
        raise CacheError(
            f"{path}: cache folder is a file (set BRDFEDIT_CACHE or --cache)"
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
