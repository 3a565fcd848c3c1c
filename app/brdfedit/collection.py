"""The user's own collection of materials (DESIGN §5.1, §11).

A collection is a list of *references* to material files (MERL ``.binary`` or
neural-BRDF ``.h5`` with its ``.json``) kept in the user data folder (platformdirs,
e.g. ``~/.local/share/brdfedit/collection/``; ``$BRDFEDIT_COLLECTION`` names another
folder). Files are never copied. Each entry caches what opening the file costs: the
material's coordinates in the control space (the (L, a, b) of each of the 5
components, with the key of the space that projected them) and, once the editor has
made it, a thumbnail PNG in ``thumbnails/`` beside the list.

Every entry remembers the size and modification time of its file (and of the
``.json`` beside a neural BRDF). A file that has disappeared is *missing*, one that
differs is *changed*, coordinates from another space are *stale*: such an entry is
marked as such wherever it is listed and is never used (not as a point of the feasible
set, not as a thumbnail) until ``brdfedit collection refresh`` reads it again.

The collection's points (:func:`feasible_points`) join the MERL points and the
material's own in the feasible set of an edit (:func:`brdfedit.gamut.edit_hull_for`).
"""

from __future__ import annotations

import datetime
import functools
import hashlib
import json
import logging
import os
import stat
from collections.abc import Callable, Iterable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import platformdirs

from . import fileio, nbrdf
from .constants import N_COMPONENTS
from .errors import BrdfEditError, InputError

__all__ = [
    "COLLECTION_ENV",
    "COLLECTION_FILE",
    "COLLECTION_VERSION",
    "MATERIAL_SUFFIXES",
    "STATUSES",
    "AddReport",
    "Collection",
    "Entry",
    "collection_dir",
    "expand_inputs",
    "feasible_points",
    "file_stamp",
]

log = logging.getLogger(__name__)

#: Environment variable naming the collection folder (default: in the user data folder).
COLLECTION_ENV = "BRDFEDIT_COLLECTION"
#: The list of entries inside the collection folder.
COLLECTION_FILE = "collection.json"
#: Bump when the list's layout changes.
COLLECTION_VERSION = 1
#: File endings a folder is searched for (any case): MERL tables and neural BRDFs.
MATERIAL_SUFFIXES = (".binary", *nbrdf.NEURAL_SUFFIXES)
#: What :meth:`Entry.status` says: usable, file gone, file differs, other space.
STATUSES = ("ok", "missing", "changed", "stale")

#: (size, mtime_ns) of the file, then of the .json beside a neural BRDF (or None).
Stamp = tuple[int, int, int | None, int | None]


def collection_dir() -> Path:
    """The collection folder: ``$BRDFEDIT_COLLECTION``, else ``collection/`` in the user
    data folder (platformdirs). It may not exist yet."""
    chosen = os.environ.get(COLLECTION_ENV)
    if chosen:
        return Path(chosen)
    return Path(platformdirs.user_data_dir("brdfedit", appauthor=False)) / "collection"


def file_stamp(path: str | os.PathLike[str]) -> Stamp | None:
    """Size and modification time of a material file (and its ``.json``); None if gone."""
    try:
        st = os.stat(path)
    except OSError:
        return None
    if not stat.S_ISREG(st.st_mode):
        return None
    side: tuple[int | None, int | None] = (None, None)
    if nbrdf.is_neural_file(path):
        try:
            js = os.stat(nbrdf.architecture_path(path))
            side = (js.st_size, js.st_mtime_ns)
        except OSError:
            return None  # a neural BRDF without its .json cannot be opened
    return (st.st_size, st.st_mtime_ns, *side)


@dataclass(frozen=True)
class Entry:
    """One referenced material.

    Attributes
    ----------
    path
        Absolute path of the file (not resolved: a link stays the link).
    name
        Display name (the file's stem).
    stamp
        :func:`file_stamp` when the coordinates were computed.
    space
        Key of the space that projected it.
    lab
        ``(5, 3)`` (L, a, b) per component as :meth:`brdfedit.material.Material.open`
        gives them (nested lists, JSON-ready).
    added
        When it was added or last refreshed (UTC, ISO 8601).
    """

    path: str
    name: str
    stamp: Stamp
    space: str
    lab: tuple[tuple[float, float, float], ...]
    added: str = ""

    @property
    def x(self) -> npt.NDArray[np.float64]:
        """``x = L / 100``, shape (5,)."""
        return np.array([row[0] for row in self.lab], dtype=np.float64) / 100.0

    def status(self, space_key: str | None = None) -> str:
        """``"ok"``, ``"missing"`` (file gone), ``"changed"`` (size or time differ from
        when it was read) or ``"stale"`` (coordinates of a space other than
        ``space_key``, when given)."""
        now = file_stamp(self.path)
        if now is None:
            return "missing"
        if tuple(now) != tuple(self.stamp):
            return "changed"
        if space_key is not None and space_key != self.space:
            return "stale"
        return "ok"

    def key(self) -> str:
        """A short id of this entry and its file version (thumbnail file names)."""
        digest = hashlib.sha256(f"{self.path}\n{list(self.stamp)}".encode())
        return digest.hexdigest()[:16]

    def to_dict(self) -> dict[str, Any]:
        """Plain data for the collection file."""
        data = asdict(self)
        data["stamp"] = list(self.stamp)
        data["lab"] = [list(row) for row in self.lab]
        return data

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Entry:
        """The inverse of :meth:`to_dict` (raises KeyError/TypeError/ValueError if bad)."""
        lab = tuple(tuple(float(v) for v in row) for row in data["lab"])
        if len(lab) != N_COMPONENTS or any(len(row) != 3 for row in lab):
            raise ValueError(f"coordinates of shape ({N_COMPONENTS}, 3) expected")
        if not all(np.isfinite(v) for row in lab for v in row):
            raise ValueError("coordinates must be finite")
        raw = list(data["stamp"])
        if len(raw) != 4:
            raise ValueError("stamp of 4 numbers expected")
        stamp: Stamp = (
            int(raw[0]),
            int(raw[1]),
            None if raw[2] is None else int(raw[2]),
            None if raw[3] is None else int(raw[3]),
        )
        return cls(
            path=str(data["path"]),
            name=str(data["name"]),
            stamp=stamp,
            space=str(data["space"]),
            lab=lab,  # type: ignore[arg-type]
            added=str(data.get("added", "")),
        )


@dataclass
class AddReport:
    """What :meth:`Collection.add` did: paths added, refreshed, already there unchanged,
    and (path, reason) of files skipped."""

    added: list[str] = field(default_factory=list)
    refreshed: list[str] = field(default_factory=list)
    unchanged: list[str] = field(default_factory=list)
    skipped: list[tuple[str, str]] = field(default_factory=list)

    def to_dict(self) -> dict[str, Any]:
        """Plain data (``--json``)."""
        return {
            "added": self.added,
            "refreshed": self.refreshed,
            "unchanged": self.unchanged,
            "skipped": [{"path": p, "reason": r} for p, r in self.skipped],
        }


def _is_material_file(path: Path) -> bool:
    return path.suffix.lower() in MATERIAL_SUFFIXES


def expand_inputs(
    specs: Iterable[str | os.PathLike[str]], suffixes: Sequence[str] = MATERIAL_SUFFIXES
) -> list[tuple[Path, bool]]:
    """Files named by ``specs``: a folder gives every file inside it (recursively, sorted)
    whose name ends in one of ``suffixes``; a file is itself.

    Returns
    -------
    list of (path, named)
        ``named`` is True for a file given by name (its failure is the user's to see),
        False for one found in a folder. Duplicates are dropped (first one kept).

    Raises
    ------
    InputError
        For a name that is neither a file nor a folder (one line naming it).
    """
    out: list[tuple[Path, bool]] = []
    seen: set[str] = set()
    lowered = tuple(s.lower() for s in suffixes)
    for spec in specs:
        path = Path(spec)
        if path.is_dir():
            found = sorted(
                p for p in path.rglob("*") if p.suffix.lower() in lowered and p.is_file()
            )
            log.info("%s: %d material files", path, len(found))
            items = [(p, False) for p in found]
        elif path.exists():
            items = [(path, True)]
        else:
            raise InputError(f"{path}: no such file or folder")
        for p, named in items:
            key = os.path.abspath(p)
            if key not in seen:
                seen.add(key)
                out.append((p, named))
    return out


def _now() -> str:
    return datetime.datetime.now(datetime.timezone.utc).replace(microsecond=0).isoformat()


def _coordinates(path: Path, space: Any) -> npt.NDArray[np.float64]:
    """(L, a, b) ``(5, 3)`` of the file as :meth:`Material.open` projects it."""
    from .material import open_source  # lazy: material imports the space and more

    table, _ = open_source(path)
    return np.asarray(space.project(table).lab, dtype=np.float64)


class Collection:
    """The entries of a collection folder, read from and written to its list.

    Parameters
    ----------
    folder
        The collection folder (default: :func:`collection_dir`).
    """

    def __init__(self, folder: str | os.PathLike[str] | None = None) -> None:
        self.folder = Path(folder) if folder is not None else collection_dir()
        self.entries: list[Entry] = []

    @property
    def file(self) -> Path:
        """The list of entries."""
        return self.folder / COLLECTION_FILE

    @property
    def thumbnails(self) -> Path:
        """Folder of the cached thumbnails."""
        return self.folder / "thumbnails"

    def thumbnail_path(self, entry: Entry) -> Path:
        """Where the thumbnail of ``entry`` (this version of its file) is cached."""
        return self.thumbnails / f"{entry.key()}.png"

    @classmethod
    def load(cls, folder: str | os.PathLike[str] | None = None) -> Collection:
        """The collection in ``folder`` (empty if it has no list yet).

        Raises
        ------
        InputError
            If the list exists but cannot be read (one line naming it and why).
        """
        coll = cls(folder)
        path = coll.file
        if not path.exists():
            return coll
        try:
            data = json.loads(path.read_text(encoding="utf-8"))
            if int(data.get("version", 0)) != COLLECTION_VERSION:
                raise ValueError(f"version {data.get('version')!r}, expected {COLLECTION_VERSION}")
            coll.entries = [Entry.from_dict(item) for item in data["materials"]]
        except (OSError, UnicodeDecodeError, ValueError, KeyError, TypeError, AttributeError) as e:
            reason = str(e).splitlines()[0] if str(e) else type(e).__name__
            raise InputError(f"{path}: not a readable collection list ({reason})") from None
        return coll

    def save(self) -> Path:
        """Write the list atomically (through :mod:`brdfedit.fileio`)."""
        self.folder.mkdir(parents=True, exist_ok=True)
        payload = {
            "version": COLLECTION_VERSION,
            "materials": [e.to_dict() for e in self.entries],
        }
        text = json.dumps(payload, indent=1, allow_nan=False) + "\n"
        written = fileio.write_text(self.file, text, overwrite=True)
        _entries_cached.cache_clear()
        return written

    def find(self, spec: str) -> list[Entry]:
        """Entries whose path is ``spec`` (as given or absolute) or whose name is it."""
        absolute = os.path.abspath(spec)
        by_path = [e for e in self.entries if e.path in (spec, absolute)]
        return by_path or [e for e in self.entries if e.name == spec]

    def search(self, query: str) -> list[Entry]:
        """Entries whose name or path holds every word of ``query`` (case-insensitive;
        ``-`` and ``_`` count as spaces)."""
        words = [w for w in query.lower().replace("-", " ").replace("_", " ").split() if w]
        out = []
        for entry in self.entries:
            flat = f"{entry.name} {entry.path}".lower().replace("-", " ").replace("_", " ")
            if all(w in flat for w in words):
                out.append(entry)
        return out

    def add(
        self,
        specs: Iterable[str | os.PathLike[str]],
        space: Any = None,
        progress: Callable[[int, int, str], None] | None = None,
    ) -> AddReport:
        """Register files (folders are searched) and compute their coordinates.

        An entry already there is refreshed if its file changed (or its coordinates are
        of another space), else left as it is. A file named directly that cannot be
        opened stops the whole call before anything is written (its error, one line);
        one found in a folder is skipped and reported.

        Parameters
        ----------
        specs
            Files and folders.
        space
            The control space (default: the cached one).
        progress
            Called as ``progress(done, total, path)`` after each file.
        """
        from .space import load_space

        files = expand_inputs(specs)
        space = space if space is not None else load_space()
        report = AddReport()
        by_path = {e.path: i for i, e in enumerate(self.entries)}
        fresh: list[Entry] = list(self.entries)
        for n, (path, named) in enumerate(files):
            absolute = os.path.abspath(path)
            index = by_path.get(absolute)
            if index is not None and fresh[index].status(space.key) == "ok":
                report.unchanged.append(absolute)
            else:
                try:
                    # Opening names what is wrong with a file (its .json missing, …).
                    stamp = file_stamp(path)
                    lab = _coordinates(path, space)
                    if stamp is None or file_stamp(path) != stamp:
                        raise InputError(f"{path}: changed or removed while it was read")
                except BrdfEditError as exc:
                    if named:
                        raise
                    log.warning("collection: skipped %s (%s)", path, exc)
                    report.skipped.append((absolute, str(exc)))
                    lab = None
                if lab is not None and stamp is not None:
                    entry = Entry(
                        path=absolute,
                        name=path.stem,
                        stamp=stamp,
                        space=space.key,
                        lab=tuple(tuple(float(v) for v in row) for row in lab),  # type: ignore[misc]
                        added=_now(),
                    )
                    if index is None:
                        by_path[absolute] = len(fresh)
                        fresh.append(entry)
                        report.added.append(absolute)
                    else:
                        fresh[index] = entry
                        report.refreshed.append(absolute)
            if progress is not None:
                progress(n + 1, len(files), str(path))
        self.entries = fresh
        if report.added or report.refreshed:
            self.save()
        return report

    def remove(self, specs: Iterable[str]) -> list[Entry]:
        """Drop the entries named by path or name (their files are left alone).

        Raises
        ------
        InputError
            For a spec that names no entry (nothing is removed then).
        """
        doomed: list[Entry] = []
        for spec in specs:
            found = self.find(spec)
            if not found:
                raise InputError(f"{spec}: not in the collection (see `brdfedit collection list`)")
            doomed.extend(e for e in found if e not in doomed)
        self.entries = [e for e in self.entries if e not in doomed]
        for entry in doomed:
            self.thumbnail_path(entry).unlink(missing_ok=True)
        if doomed:
            self.save()
        return doomed

    def refresh(self, prune: bool = False, space: Any = None) -> AddReport:
        """Read again every changed or stale entry; with ``prune``, drop the missing ones
        (else they stay, marked). Entries that cannot be read any more are skipped."""
        from .space import load_space

        space = space if space is not None else load_space()
        statuses = {e.path: e.status(space.key) for e in self.entries}
        if prune:
            gone = [e for e in self.entries if statuses[e.path] == "missing"]
            self.entries = [e for e in self.entries if statuses[e.path] != "missing"]
            if gone:
                self.save()
        todo = [e.path for e in self.entries if statuses[e.path] in ("changed", "stale")]
        report = AddReport()
        for path in todo:
            try:
                one = self.add([path], space=space)
            except BrdfEditError as exc:
                log.warning("collection: %s not refreshed (%s)", path, exc)
                report.skipped.append((path, str(exc)))
                continue
            report.refreshed.extend(one.refreshed)
        report.unchanged = [e.path for e in self.entries if statuses.get(e.path) == "ok"]
        return report

    def usable(self, space_key: str | None) -> list[Entry]:
        """The entries whose file is unchanged and whose coordinates are of ``space_key``
        (the others are logged, never used)."""
        out = []
        for entry in self.entries:
            status = entry.status(space_key)
            if status == "ok":
                out.append(entry)
            else:
                log.warning("collection: %s is %s; not used", entry.path, status)
        return out


def _list_stamp(folder: Path) -> tuple[int, int] | None:
    try:
        st = (folder / COLLECTION_FILE).stat()
    except OSError:
        return None
    return (st.st_size, st.st_mtime_ns)


@functools.lru_cache(maxsize=4)
def _entries_cached(folder: str, list_stamp: tuple[int, int]) -> tuple[Entry, ...]:
    try:
        return tuple(Collection.load(folder).entries)
    except BrdfEditError as exc:
        log.warning("collection not used: %s", exc)
        return ()


def feasible_points(
    space_key: str | None = None, folder: str | os.PathLike[str] | None = None
) -> tuple[tuple[str, ...], npt.NDArray[np.float64]]:
    """The collection's usable points: their paths and ``x = L / 100`` ``(n, 5)``.

    Entries missing, changed or of another space are left out (and logged): each call
    checks every file's size and time (the list itself is read once per version).

    Parameters
    ----------
    space_key
        Key of the space edits use (default: the cached space's).
    folder
        The collection folder (default: :func:`collection_dir`).
    """
    where = Path(folder) if folder is not None else collection_dir()
    stamp = _list_stamp(where)
    entries = _entries_cached(str(where), stamp) if stamp is not None else ()
    if not entries:
        return (), np.zeros((0, N_COMPONENTS))
    if space_key is None:
        from .space import load_space

        space_key = load_space().key
    coll = Collection(where)
    coll.entries = list(entries)
    usable = coll.usable(space_key)
    x = np.array([e.x for e in usable], dtype=np.float64).reshape(-1, N_COMPONENTS)
    return tuple(e.path for e in usable), x
