"""Thumbnails of the presets and of the user's collection for the Library panel,
rendered once and cached; the collection's side of the panel (:class:`CollectionView`).

A background thread tabulates the presets' neural BRDFs (the slow part, ~0.4 s each);
the UI thread renders each table once with a small renderer in the window's GL
context, writes the PNG to the cache folder and shows it as a texture. Cached PNGs are
keyed by a hash of the preset's weights file and of the thumbnail recipe, so they are
re-rendered only when either changes. A collection entry's thumbnail is cached in the
collection folder (:meth:`brdfedit.collection.Collection.thumbnail_path`), keyed by the
version of its file; only entries whose file is unchanged get one.

:class:`ThumbnailRenderer` is the rendering part, shared with the sweep strip's
thumbnails of arbitrary tables (:class:`brdfedit.gui.apps_state.TableThumbnails`).
"""

from __future__ import annotations

import functools
import hashlib
import logging
import queue
import threading
import time
from collections.abc import Hashable
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .. import config, fileio, nbrdf
from ..collection import Collection, Entry, collection_dir
from ..errors import BrdfEditError
from . import backend

log = logging.getLogger(__name__)

__all__ = [
    "COLLECTION_KEY",
    "THUMBNAIL_SIZE",
    "THUMBNAIL_VERSION",
    "CollectionView",
    "ThumbnailRenderer",
    "Thumbnails",
    "filter_names",
]

#: Side of a thumbnail in pixels.
THUMBNAIL_SIZE = 96
#: Bump when the thumbnail recipe changes (part of the cache key).
THUMBNAIL_VERSION = "thumb-v1"
_SAMPLES = 48
#: Thumbnail keys of collection entries: this prefix, then the file's path.
COLLECTION_KEY = "collection:"
#: Seconds between checks of the collection's files (a stat each) while it is shown.
_STATUS_EVERY = 2.0


def filter_names(names: tuple[str, ...] | list[str], query: str) -> list[str]:
    """Names containing every word of ``query`` (case-insensitive, ``-``/``_`` ignored)."""
    words = [w for w in query.lower().replace("-", " ").replace("_", " ").split() if w]
    out = []
    for name in names:
        flat = name.lower().replace("-", " ").replace("_", " ")
        if all(w in flat for w in words):
            out.append(name)
    return out


@functools.lru_cache(maxsize=256)
def _weights_hash(name: str) -> str:
    # Cached: every visible thumbnail asks for its path each frame until it exists, and
    # the preset files do not change while the editor runs.
    digest = hashlib.sha256(THUMBNAIL_VERSION.encode())
    digest.update(f"{THUMBNAIL_SIZE}:{_SAMPLES}".encode())
    try:
        path = nbrdf._path_of(name)
        digest.update(path.read_bytes())
        json_path = path.with_suffix(".json")
        if json_path.is_file():
            digest.update(json_path.read_bytes())
    except (OSError, AttributeError):
        digest.update(name.encode())
    return digest.hexdigest()[:16]


class ThumbnailRenderer:
    """Small sphere renders of tables as GL textures, made on the UI thread a few sample
    passes at a time (:meth:`step`), so the window never stalls.

    Without a GL context (``ctx`` None) or when no renderer can be made, each thumbnail
    is a CPU preview (:func:`brdfedit.gui.backend.lookup_preview`). Subclasses say
    where the tables come from (:meth:`_next`) and may keep the finished pictures
    (:meth:`_finished`).

    Parameters
    ----------
    ctx
        The window's moderngl context (``None``: no textures, for tests of the logic).
    size
        Side of a thumbnail in pixels.
    samples
        Samples per pixel of each thumbnail.
    """

    def __init__(self, ctx: Any, size: int, samples: int) -> None:
        self.ctx = ctx
        self.size = size
        self.samples = samples
        self._textures: dict[Hashable, Any] = {}
        self._renderer: Any = None  # made on first use; False: none, CPU previews
        self._current: Hashable | None = None
        self._rgb: NDArray[np.float32] | None = None

    def _next_table(self) -> tuple[Hashable, NDArray[np.float32]] | None:
        """The next table to render and its key, ``None`` when there is none yet."""
        raise NotImplementedError

    def _on_finished(self, key: Hashable, image: NDArray[np.uint8]) -> None:
        """A thumbnail is done (before its texture is made); ``image`` (size, size, 4)."""

    def _on_failed(self, key: Hashable) -> None:
        """Rendering the thumbnail of ``key`` failed (already logged)."""

    @property
    def rendering(self) -> bool:
        """Whether a thumbnail is half made."""
        return self._current is not None

    def step(self, budget_ms: float) -> int:
        """Render for up to ``budget_ms``; returns how many thumbnails were finished."""
        made = 0
        start = time.perf_counter()
        while (time.perf_counter() - start) * 1000.0 < budget_ms:
            key = self._current
            try:
                if key is None:
                    item = self._next_table()
                    if item is None:
                        break
                    key = item[0]
                    self._begin(*item)
                image = self._advance()
            except Exception:
                log.warning("thumbnail of %s failed", key, exc_info=True)
                self._current = self._rgb = None
                self._on_failed(key)
                continue
            if image is not None:
                self._current = None
                self._on_finished(key, image)
                self.upload(key, image)
                made += 1
        return made

    def texture_id(self, key: Hashable) -> int | None:
        """The GL texture of a finished thumbnail, ``None`` if there is none."""
        texture = self._textures.get(key)
        return None if texture is None else int(texture.glo)

    def upload(self, key: Hashable, image: NDArray[np.uint8]) -> None:
        """Make ``image`` (h, w, 4) the texture of ``key``."""
        if self.ctx is None:
            self._textures[key] = _FakeTexture()
            return
        h, w = image.shape[:2]
        self._textures[key] = self.ctx.texture((w, h), 4, np.ascontiguousarray(image).tobytes())

    def clear(self) -> None:
        """Forget every texture and the thumbnail being made."""
        for texture in self._textures.values():
            release = getattr(texture, "release", None)
            if release is not None:
                release()
        self._textures.clear()
        self._current = self._rgb = None

    def _begin(self, key: Hashable, rgb: NDArray[np.float32]) -> None:
        self._current, self._rgb = key, rgb
        if self.ctx is None:
            return
        if self._renderer is None:
            try:
                renderer = backend.create_renderer(self.ctx, (self.size, self.size))
                renderer.set_mesh("sphere")
                renderer.set_environment("studio")
                self._renderer = renderer
            except Exception as exc:
                log.warning("thumbnails: no GL renderer (%s), CPU previews", exc)
                self._renderer = False
        if self._renderer is not False:
            self._renderer.set_material(rgb)

    def _advance(self) -> NDArray[np.uint8] | None:
        """One sample pass; the finished (size, size, 4) image once it has its samples."""
        rgb = self._rgb
        assert rgb is not None
        if self.ctx is None or self._renderer is False:
            self._rgb = None
            return backend.lookup_preview(rgb, self.size)
        self._renderer.render_samples(1)
        if int(self._renderer.sample_count) < self.samples:
            return None
        self._rgb = None
        image = np.asarray(self._renderer.read_display(), dtype=np.uint8)
        if image.shape[-1] == 3:
            image = np.concatenate([image, np.full((*image.shape[:2], 1), 255, np.uint8)], -1)
        return image


class Thumbnails(ThumbnailRenderer):
    """Preset thumbnails as GL textures, tabulated in the background and cached as PNGs.

    Parameters
    ----------
    ctx
        The window's moderngl context (``None``: no textures, for tests of the logic).
    folder
        Cache folder (default: ``cache_dir()/thumbnails``).
    """

    def __init__(self, ctx: Any, folder: Path | None = None) -> None:
        super().__init__(ctx, THUMBNAIL_SIZE, _SAMPLES)
        self.folder = folder or (config.cache_dir() / "thumbnails")
        self.folder.mkdir(parents=True, exist_ok=True)
        self._broken: set[str] = set()
        self._wanted: list[str] = []
        self._requested: set[str] = set()
        self._tables: queue.Queue[tuple[str, NDArray[np.float32]]] = queue.Queue(maxsize=2)
        self._placeholder: Any = None
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._paused = threading.Event()
        self._thread: threading.Thread | None = None
        self._entries: dict[str, tuple[Entry, Path]] = {}

    def add_entry(self, entry: Entry, collection: Collection) -> str:
        """Make a collection entry thumbnailable; returns its key (:data:`COLLECTION_KEY`
        + path). Register only entries whose file is unchanged."""
        key = f"{COLLECTION_KEY}{entry.path}"
        known = self._entries.get(key)
        if known is None or known[0] != entry:
            with self._lock:
                self._broken.discard(key)
                self._requested.discard(key)
            self._entries[key] = (entry, collection.thumbnail_path(entry))
        return key

    def path(self, name: str) -> Path:
        """The cached PNG of a preset or of a collection entry."""
        entry = self._entries.get(name)
        if entry is not None:
            return entry[1]
        return self.folder / f"{name}-{_weights_hash(name)}.png"

    def texture_id(self, name: Hashable) -> int | None:
        """The GL texture of a preset's thumbnail, or ``None`` while it is being made."""
        made = super().texture_id(name)
        if made is not None or name in self._broken:
            return made
        assert isinstance(name, str)
        path = self.path(name)
        if path.is_file():
            try:
                self.upload(name, _read_png(path))
                return super().texture_id(name)
            except OSError:
                path.unlink(missing_ok=True)
        with self._lock:
            if name not in self._requested:
                self._requested.add(name)
                self._wanted.append(name)
        self._ensure_thread()
        return None

    def placeholder_id(self) -> int:
        """A plain dark texture shown while a thumbnail is being made."""
        if self._placeholder is None and self.ctx is not None:
            image = np.zeros((4, 4, 4), dtype=np.uint8)
            image[..., :3] = 48
            image[..., 3] = 255
            self._placeholder = self.ctx.texture((4, 4), 4, image.tobytes())
        return int(self._placeholder.glo) if self._placeholder is not None else 0

    @property
    def pending(self) -> int:
        """Thumbnails still to be made."""
        with self._lock:
            return len(self._wanted) + self._tables.qsize() + self.rendering

    def pause(self, paused: bool) -> None:
        """Hold the background tabulation (e.g. while the user edits)."""
        if paused:
            self._paused.set()
        else:
            self._paused.clear()

    def step(self, budget_ms: float = 30.0) -> int:
        """Spend up to ``budget_ms`` rendering thumbnails (see
        :meth:`ThumbnailRenderer.step`); returns how many were finished."""
        return super().step(budget_ms)

    def stop(self) -> None:
        """End the background thread."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5.0)

    # ------------------------------------------------------------------ internals

    def _next_table(self) -> tuple[Hashable, NDArray[np.float32]] | None:
        try:
            return self._tables.get_nowait()
        except queue.Empty:
            return None

    def _on_finished(self, key: Hashable, image: NDArray[np.uint8]) -> None:
        try:
            path = self.path(str(key))
            path.parent.mkdir(parents=True, exist_ok=True)
            _write_png(path, image)
        except BrdfEditError as exc:
            log.warning("thumbnail not cached: %s", exc)  # still shown

    def _on_failed(self, key: Hashable) -> None:
        self._broken.add(str(key))

    def _ensure_thread(self) -> None:
        if self._thread is None:
            self._thread = threading.Thread(target=self._loop, name="brdfedit-thumbs", daemon=True)
            self._thread.start()

    def _loop(self) -> None:
        while not self._stop.is_set():
            if self._paused.is_set():
                time.sleep(0.1)
                continue
            with self._lock:
                name = self._wanted.pop(0) if self._wanted else None
            if name is None:
                time.sleep(0.1)
                continue
            try:
                rgb = np.asarray(self._table(name).rgb, dtype=np.float32)
            except Exception:
                log.warning("thumbnail of %s failed", name, exc_info=True)
                self._broken.add(name)
                continue
            while not self._stop.is_set():
                try:
                    self._tables.put((name, rgb), timeout=0.2)
                    break
                except queue.Full:
                    continue

    def _table(self, name: str) -> Any:
        entry = self._entries.get(name)
        if entry is None:
            return nbrdf.preset(name)
        from ..material import open_source

        return open_source(entry[0].path)[0]


class CollectionView:
    """The "My materials" side of the Library: the user's collection, searchable.

    The list is read again when its file changes, the files' statuses (a stat each) at
    most every :data:`_STATUS_EVERY` seconds; :meth:`add` registers files in a
    background thread (computing coordinates takes a second or two per file).

    Parameters
    ----------
    folder
        The collection folder (default: :func:`brdfedit.collection.collection_dir`).
    """

    def __init__(self, folder: Path | None = None) -> None:
        self.folder = folder
        self.message = ""
        self._coll = Collection(folder)
        self._list_stamp: tuple[int, int] | None = None
        self._statuses: dict[str, str] = {}
        self._checked = 0.0
        self._adding: threading.Thread | None = None

    @property
    def busy(self) -> bool:
        """Whether an :meth:`add` is running."""
        return self._adding is not None and self._adding.is_alive()

    def collection(self) -> Collection:
        """The collection as its list file now says (an unreadable list: empty, with
        :attr:`message` saying why)."""
        where = self.folder or collection_dir()
        try:
            st = (where / "collection.json").stat()
            stamp: tuple[int, int] | None = (st.st_size, st.st_mtime_ns)
        except OSError:
            stamp = None
        if stamp != self._list_stamp:
            self._list_stamp = stamp
            self._checked = 0.0
            try:
                self._coll = Collection.load(where)
            except BrdfEditError as exc:
                log.warning("collection not shown: %s", exc)
                self.message = str(exc)
                self._coll = Collection(where)
        return self._coll

    def items(self, query: str = "") -> list[tuple[Entry, str]]:
        """Entries matching ``query`` (every word, in the name or path) and their status
        (``"ok"``, ``"missing"``, ``"changed"``; see :meth:`Entry.status`)."""
        coll = self.collection()
        now = time.monotonic()
        if now - self._checked >= _STATUS_EVERY:
            self._statuses = {e.path: e.status() for e in coll.entries}
            self._checked = now
        entries = coll.search(query) if query.strip() else coll.entries
        return [(e, self._statuses.get(e.path) or e.status()) for e in entries]

    def add(self, paths: list[str]) -> bool:
        """Register files and folders in the background; False while another add runs."""
        if self.busy:
            self.message = "still adding the previous files"
            return False
        self.message = f"adding {len(paths)} item{'s' * (len(paths) > 1)}…"

        def work() -> None:
            try:
                report = Collection.load(self.folder).add(paths)
            except BrdfEditError as exc:
                self.message = f"not added: {exc}"
                return
            except Exception as exc:  # a thread must not die silently
                log.warning("adding to the collection failed", exc_info=True)
                self.message = f"not added: {exc}"
                return
            skipped = f", {len(report.skipped)} skipped" if report.skipped else ""
            self.message = (
                f"{len(report.added)} added, {len(report.refreshed)} refreshed, "
                f"{len(report.unchanged)} already there{skipped}"
            )
            self._list_stamp = None  # read again on the next frame

        self._adding = threading.Thread(target=work, name="brdfedit-collection", daemon=True)
        self._adding.start()
        return True

    def wait(self, timeout: float | None = None) -> None:
        """Wait for a running :meth:`add` (tests, closing the window)."""
        if self._adding is not None:
            self._adding.join(timeout)


class _FakeTexture:
    glo = 0


def _read_png(path: Path) -> NDArray[np.uint8]:
    from PIL import Image

    with Image.open(path) as image:
        return np.asarray(image.convert("RGBA"), dtype=np.uint8)


def _write_png(path: Path, image: NDArray[np.uint8]) -> None:
    from PIL import Image

    fileio.write_file(path, lambda tmp: Image.fromarray(image).save(tmp, format="PNG"), True)
