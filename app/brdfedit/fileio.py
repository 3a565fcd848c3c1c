"""One safe way to write files: the overwrite rule and atomic replacement.

Every file brdfedit writes (MERL tables, pictures, linear images, caches, the editor's
preferences and autosave) goes through :func:`write_file` / :func:`write_files`:

- the target is checked first (:func:`check_target`): a folder, a device, a FIFO, a
  socket, a dangling symlink or a symlink loop is refused even with ``force``; an
  existing regular file is replaced only with ``force``; a file that is also an input
  of the same command is never replaced; a symlink to a regular file writes the file
  it points to (the link stays);
- the data go to a temporary file in the target's folder, named
  ``.brdfedit-tmp-PID-RANDOM`` (short, so a legal 255-byte target name still works),
  which is flushed, fsynced, renamed over the target, and the folder is fsynced;
- the new file's mode follows the umask (like a plain ``open()``), for every output;
- any failure or interruption (exception, ``KeyboardInterrupt``, the ``SystemExit`` the
  CLI raises on SIGTERM) removes the temporary file; temporary files of killed runs
  are recognised by their prefix and removed when their process is gone.
"""

from __future__ import annotations

import contextlib
import errno
import logging
import os
import re
import secrets
import stat
import time
from collections.abc import Callable, Iterable, Iterator, Sequence
from pathlib import Path
from typing import Any

from .errors import DatasetError, InputError

__all__ = [
    "MAX_NAME_BYTES",
    "STALE_AGE_S",
    "TEMP_PREFIX",
    "TargetExistsError",
    "check_folder_writable",
    "check_target",
    "create_folders",
    "defer_while_held",
    "kind_of",
    "missing_folders",
    "placed_files",
    "read_mat",
    "remove_created_folders",
    "remove_stale_temps",
    "write_bytes",
    "write_file",
    "write_files",
    "write_text",
]

log = logging.getLogger(__name__)

#: Prefix of every temporary file; with the writer's pid it marks a file as ours.
TEMP_PREFIX = ".brdfedit-tmp-"
_TEMP_RE = re.compile(re.escape(TEMP_PREFIX) + r"(\d+)-[0-9a-f]{8}$")
#: Random names tried for one temporary file (or backup link) before giving up.
_NAME_TRIES = 16
#: A temporary file of a process that is gone is removed only once it is this old
#: (seconds): a writer in another PID namespace sharing the folder keeps its file.
STALE_AGE_S = 60.0
#: Longest file name (one path component) most file systems take, in bytes.
MAX_NAME_BYTES = 255

Writer = Callable[[Path], None]
PathLike = str | os.PathLike[str]


#: Every file this process put in place, in order (the CLI checks against it whether
#: a command's outputs were all written when a signal arrives).
_placed: list[Path] = []


def placed_files() -> list[Path]:
    """The files :func:`write_files` has put in place in this process, oldest first
    (absolute paths; a symlink's target where the output was a symlink)."""
    return list(_placed)


#: Depth of :func:`_signals_held` sections of the main thread, and what a signal
#: handler asked to do once the outermost one ends (see :func:`defer_while_held`).
_held = 0
_deferred: list[Callable[[], None]] = []


@contextlib.contextmanager
def _signals_held() -> Iterator[None]:
    """A section of the main thread in which a signal handler that asks
    (:func:`defer_while_held`) acts only once the section is over: a set of files is
    renamed into place and recorded in :func:`placed_files` as a whole or not at all.
    (Masking the signals would not do: another thread would take them.)"""
    import threading

    if threading.current_thread() is not threading.main_thread():
        yield  # handlers run in the main thread only: nothing to hold here
        return
    global _held
    _held += 1
    try:
        yield
    finally:
        _held -= 1
        if _held == 0 and _deferred:
            action = _deferred[0]
            _deferred.clear()
            action()


def defer_while_held(action: Callable[[], None]) -> bool:
    """For a signal handler: run ``action`` at the end of the current commit section
    (return True), or return False when none is in progress (act now)."""
    if _held == 0:
        return False
    _deferred.append(action)
    return True


class TargetExistsError(InputError):
    """The output exists and overwriting was not allowed (the GUI asks instead)."""


def kind_of(mode: int) -> str:
    """What a file of ``st_mode`` ``mode`` is, for a message: "a folder", "a FIFO",
    "a socket", "a device" or "not a regular file"."""
    if stat.S_ISDIR(mode):
        return "a folder"
    if stat.S_ISFIFO(mode):
        return "a FIFO"
    if stat.S_ISSOCK(mode):
        return "a socket"
    if stat.S_ISCHR(mode) or stat.S_ISBLK(mode):
        return "a device"
    return "not a regular file"


def _os_reason(exc: OSError) -> str:
    if exc.errno == errno.ENAMETOOLONG:
        return f"file name too long (at most {MAX_NAME_BYTES} bytes per name)"
    return exc.strerror or str(exc)


def _same_file(a: os.stat_result, b: os.stat_result) -> bool:
    return (a.st_dev, a.st_ino) == (b.st_dev, b.st_ino)


def check_target(
    path: PathLike,
    force: bool,
    inputs: Iterable[PathLike | None] = (),
    option: str = "",
) -> Path:
    """Check that ``path`` may be written; return the path to write.

    Parameters
    ----------
    path
        The output the user named.
    force
        Whether an existing regular file may be replaced (``--force``).
    inputs
        Files the same command reads (preset names and ``None`` are ignored); none of
        them may be the output.
    option
        The option that named the output (e.g. ``"-o"``), for the message.

    Returns
    -------
    Path
        ``path``, or the regular file a symlink at ``path`` points to.

    Raises
    ------
    TargetExistsError
        ``path`` is an existing regular file and ``force`` is False.
    InputError
        Any other reason it cannot be written (one line naming the path).
    """
    text = os.fspath(path)
    label = f"{option} {text}" if option else text
    if not text:
        raise InputError(f"{option or 'output'}: empty file name")
    p = Path(text)
    # The text, not the Path: Path("new/") and Path("sub/.") drop what marks a folder.
    if os.path.basename(text) in ("", ".", "..") or p.name in ("", ".", ".."):
        raise InputError(f"{label}: is a folder name; give a file name (e.g. {p / 'out'})")
    if len(os.fsencode(p.name)) > MAX_NAME_BYTES:
        size = len(os.fsencode(p.name))
        raise InputError(f"{label}: file name too long ({size} bytes; at most {MAX_NAME_BYTES})")
    folder = p.parent
    try:
        folder_st = folder.stat()
    except FileNotFoundError:
        raise InputError(f"{label}: folder {folder} does not exist") from None
    except OSError as exc:
        if exc.errno == errno.ENOTDIR:
            raise InputError(f"{label}: {folder} is not a folder") from None
        raise InputError(f"{label}: folder {folder}: {_os_reason(exc)}") from None
    if not stat.S_ISDIR(folder_st.st_mode):
        raise InputError(f"{label}: {folder} is not a folder")
    try:
        lst = p.lstat()
    except FileNotFoundError:
        target, st = p, None
    except OSError as exc:
        raise InputError(f"{label}: {_os_reason(exc)}") from None
    else:
        target = p
        st = lst
        if stat.S_ISLNK(lst.st_mode):
            try:
                st = p.stat()
            except OSError as exc:
                why = "a symlink loop" if exc.errno == errno.ELOOP else "a dangling symlink"
                raise InputError(f"{label}: is {why}; refusing to write through it") from None
            if not stat.S_ISREG(st.st_mode):
                raise InputError(
                    f"{label}: is a symlink to {kind_of(st.st_mode)}; refusing to write it"
                )
            target = p.resolve()
        elif not stat.S_ISREG(lst.st_mode):
            raise InputError(f"{label}: is {kind_of(lst.st_mode)}; refusing to write it")
    if st is not None:
        for item in inputs:
            if item is None:
                continue
            try:
                other = os.stat(item)
            except (OSError, ValueError):
                continue  # a preset name, or an input that is not a file
            if _same_file(st, other):
                raise InputError(
                    f"{label}: is also an input ({os.fspath(item)}); refusing to overwrite it"
                )
        if not force:
            raise TargetExistsError(f"{label}: file exists (use --force to overwrite)")
    return target


def missing_folders(path: PathLike, option: str = "") -> list[Path]:
    """Check that the folder ``path`` exists or can be made; list what must be made.

    Nothing is created: a command checks its output folder with its other arguments
    and creates it (:func:`create_folders`) only when it writes.

    Parameters
    ----------
    path
        The folder the user named.
    option
        The option that named it (e.g. ``"--save-dir"``), for the message.

    Returns
    -------
    list of Path
        The folders to create, outermost first (empty when ``path`` is a folder).

    Raises
    ------
    InputError
        ``path`` or a folder above it exists but is not a folder (a file, a dangling
        symlink, ...), or the nearest existing folder is not writable (one line).
    """
    text = os.fspath(path)
    label = f"{option} {text}" if option else text
    if not text:
        raise InputError(f"{option or 'folder'}: empty folder name")
    missing: list[Path] = []
    current = Path(text)
    while True:
        if current.parent == current and not current.exists():
            raise InputError(f"{label}: {current} does not exist")  # no root to build on
        try:
            st = current.stat()
        except FileNotFoundError:
            if current.is_symlink():
                raise InputError(f"{label}: {current} is a dangling symlink") from None
            missing.append(current)
            current = current.parent
            continue
        except NotADirectoryError:
            current = current.parent  # a file above: reported when the walk reaches it
            continue
        except OSError as exc:
            raise InputError(f"{label}: {current}: {_os_reason(exc)}") from None
        if not stat.S_ISDIR(st.st_mode):
            what = "a file" if stat.S_ISREG(st.st_mode) else kind_of(st.st_mode)
            where = "is" if current == Path(text) else f"{current} is"
            raise InputError(f"{label}: {where} {what}, not a folder")
        if not os.access(current, os.W_OK | os.X_OK):
            why = _unwritable(current)
            if missing:
                raise InputError(f"{label}: cannot create it: folder {current} {why}")
            raise InputError(f"{label}: cannot write there: folder {current} {why}")
        break
    missing.reverse()
    return missing


def create_folders(folders: Sequence[Path], option: str = "") -> list[Path]:
    """Create ``folders`` (from :func:`missing_folders`, outermost first).

    A folder that appeared meanwhile (made by someone else) is used, not counted as
    ours. On a failure the folders this call made are removed again.

    Returns
    -------
    list of Path
        The folders this call made (for :func:`remove_created_folders`).

    Raises
    ------
    InputError
        A folder cannot be created (one line naming it).
    """
    created: list[Path] = []
    for folder in folders:
        label = f"{option} {folder}" if option else os.fspath(folder)
        try:
            folder.mkdir()
        except FileExistsError:
            if folder.is_dir():
                continue  # someone else's: used, and never removed by us
            remove_created_folders(created)
            raise InputError(f"{label}: cannot create folder: a file is in the way") from None
        except OSError as exc:
            remove_created_folders(created)
            raise InputError(f"{label}: cannot create folder: {_os_reason(exc)}") from None
        created.append(folder)
        log.info("created folder %s", folder)
    return created


def check_folder_writable(path: PathLike, option: str = "", named: PathLike | None = None) -> None:
    """Refuse, before the work, an output whose folder cannot be written to.

    A check to pair with :func:`check_target` (whose result ``path`` is) in commands
    that work a while before writing: a read-only file system or a folder without
    write permission is named at once instead of after the work.

    Parameters
    ----------
    path
        The file to write (what :func:`check_target` returned).
    option
        The option that named the output (e.g. ``"-o"``), for the message.
    named
        The output as the user named it (default ``path``), for the message.

    Raises
    ------
    InputError
        One line naming the option, the output and why its folder cannot be written.
    """
    text = os.fspath(named if named is not None else path)
    label = f"{option} {text}" if option else text
    folder = Path(path).parent
    if os.access(folder, os.W_OK | os.X_OK):
        return
    raise InputError(f"{label}: cannot write there: folder {folder} {_unwritable(folder)}")


def _unwritable(folder: Path) -> str:
    """Why ``folder``, which :func:`os.access` says cannot be written, cannot be: "is on
    a read-only file system" or "is not writable" (permissions)."""
    try:
        read_only = bool(os.statvfs(folder).f_flag & os.ST_RDONLY)
    except (OSError, AttributeError):  # no statvfs (Windows): say what access() said
        read_only = False
    return "is on a read-only file system" if read_only else "is not writable"


def remove_created_folders(folders: Sequence[Path]) -> None:
    """Remove what :func:`create_folders` made (its return value), innermost first,
    where still empty (a command that fails after creating its output folder leaves
    nothing behind)."""
    for folder in reversed(folders):
        try:
            folder.rmdir()
        except FileNotFoundError:
            continue
        except OSError as exc:  # not empty (someone else's file) or not ours to remove
            log.warning("leaving folder %s: %s", folder, _os_reason(exc))


def _fresh_name(folder: Path, create: Callable[[Path], None]) -> Path | None:
    """``create(path)`` at a fresh temporary name in ``folder`` (:data:`TEMP_PREFIX`,
    pid, random part, so :func:`remove_stale_temps` knows it); returns that path.

    A name already taken (``create`` raises FileExistsError) is retried with another
    random part, up to :data:`_NAME_TRIES` times; then None. Other errors propagate.
    """
    for _ in range(_NAME_TRIES):
        path = folder / f"{TEMP_PREFIX}{os.getpid()}-{secrets.token_hex(4)}"
        try:
            create(path)
        except FileExistsError:
            continue
        return path
    return None


def _create_empty(path: Path) -> None:
    # O_EXCL reserves the name; the mode follows the umask as for open().
    os.close(os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666))


def _make_temp(folder: Path) -> Path:
    tmp = _fresh_name(folder, _create_empty)
    if tmp is None:
        raise InputError(f"{folder}: cannot make a temporary file")
    return tmp


def _fsync_path(path: Path, directory: bool = False) -> None:
    flags = os.O_RDONLY | (getattr(os, "O_DIRECTORY", 0) if directory else 0)
    try:
        fd = os.open(path, flags)
    except OSError:
        if directory:
            return  # some systems cannot open folders; the rename is still atomic
        raise
    try:
        os.fsync(fd)
    except OSError:
        if not directory:
            raise
        log.debug("folder fsync not supported for %s", path)
    finally:
        os.close(fd)


def _pid_alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True  # someone else's live process
    except OSError:
        return True
    return True


def remove_stale_temps(folder: PathLike) -> list[Path]:
    """Remove temporary files of brdfedit runs that were killed (their pid is gone).

    Only regular files owned by this user whose name matches :data:`TEMP_PREFIX` and
    ``PID-XXXXXXXX``, older than :data:`STALE_AGE_S`, are touched; files of live
    processes are left alone.

    Returns
    -------
    list of Path
        The files removed.
    """
    removed: list[Path] = []
    try:
        entries = list(os.scandir(folder))
    except OSError as exc:
        log.debug("no stale temporary files looked for in %s: %s", folder, exc)
        return removed
    uid = os.getuid() if hasattr(os, "getuid") else None
    for entry in entries:
        m = _TEMP_RE.match(entry.name)
        if m is None:
            continue
        try:
            st = entry.stat(follow_symlinks=False)
        except OSError as exc:  # gone meanwhile (another run cleaned it), or unreadable
            log.debug("stale temporary %s left alone: %s", entry.path, exc)
            continue
        if not stat.S_ISREG(st.st_mode) or (uid is not None and st.st_uid != uid):
            continue
        if time.time() - st.st_mtime < STALE_AGE_S:
            continue
        if _pid_alive(int(m.group(1))):
            continue
        with contextlib.suppress(OSError):
            os.unlink(entry.path)
            removed.append(Path(entry.path))
            log.info("removed stale temporary file %s", entry.path)
    return removed


def write_files(
    items: Sequence[tuple[PathLike, Writer]],
    overwrite: bool,
    inputs: Iterable[PathLike | None] = (),
    option: str = "",
    folders: Sequence[Path] = (),
) -> list[Path]:
    """Write several files atomically: all temporaries first, then all renames.

    Parameters
    ----------
    items
        (target, writer) pairs; ``writer(tmp)`` writes the whole content to the path
        ``tmp`` it is given (which exists, empty).
    overwrite
        Whether existing regular files may be replaced.
    inputs
        Files the command reads, never replaced.
    option
        Option name for messages.
    folders
        Folders to create first (:func:`missing_folders`, outermost first); those
        made here are removed again if the write fails.

    Returns
    -------
    list of Path
        The paths written (a symlink's target where the output was a symlink).

    Raises
    ------
    InputError
        Target refused (see :func:`check_target`) or an OS error while writing (one
        line naming the file); nothing is left behind.
    """
    created = create_folders(folders, option)
    try:
        return _write_files(items, overwrite, inputs, option)
    except BaseException:
        remove_created_folders(created)
        raise


def _write_files(
    items: Sequence[tuple[PathLike, Writer]],
    overwrite: bool,
    inputs: Iterable[PathLike | None],
    option: str,
) -> list[Path]:
    input_list = list(inputs)
    targets = [check_target(p, overwrite, input_list, option) for p, _ in items]
    if len({os.path.abspath(t) for t in targets}) != len(targets):
        raise InputError("the same file is named for two outputs")
    temps: list[Path] = []
    current = targets[0] if targets else Path(".")
    try:
        for target, (_, writer) in zip(targets, items, strict=True):
            current = target
            folder = target.parent
            remove_stale_temps(folder)
            with _signals_held():  # a signal between the two would leave the file behind
                temps.append(_make_temp(folder))
            writer(temps[-1])
            _fsync_path(temps[-1])
        with _signals_held():
            _commit_all(targets, temps, overwrite, option)
            _placed.extend(Path(os.path.abspath(t)) for t in targets)
        for folder in {t.parent for t in targets}:
            _fsync_path(folder, directory=True)
    except OSError as exc:
        reason = _os_reason(exc)
        if exc.errno is None and _disk_full(current.parent):
            # numpy's short write ("196608 requested and 14304 written") gives no errno.
            reason = f"{os.strerror(errno.ENOSPC)} ({reason})"
        raise InputError(f"{current}: cannot write: {reason}") from None
    finally:
        for tmp in temps:
            with contextlib.suppress(OSError):
                os.unlink(tmp)
    return targets


def _disk_full(folder: Path) -> bool:
    """Whether the file system of ``folder`` has no block left for this user."""
    try:
        return os.statvfs(folder).f_bavail == 0
    except (OSError, AttributeError):
        return False


def _backup(target: Path) -> Path | None:
    """A hard link to the file at ``target`` (to put back if a later rename fails)."""
    if not os.path.isfile(target):
        return None
    try:
        return _fresh_name(target.parent, lambda backup: os.link(target, backup))
    except OSError as exc:
        log.debug("no backup link of %s (%s): a failed rename cannot put it back", target, exc)
        return None


def _commit_all(targets: list[Path], temps: list[Path], overwrite: bool, option: str) -> None:
    """Rename every temporary file into place; if one fails, undo the earlier ones."""
    placed: list[tuple[Path, Path | None]] = []
    try:
        for target, tmp in zip(targets, temps, strict=True):
            backup = _backup(target) if len(targets) > 1 else None
            try:
                if not overwrite:
                    _link_new(tmp, target)
                else:
                    # Checked again: something may have appeared there while we wrote.
                    check_target(target, True, (), option)
                    os.replace(tmp, target)
            except BaseException:
                if backup is not None:
                    os.unlink(backup)
                raise
            placed.append((target, backup))
    except BaseException as exc:
        for target, backup in reversed(placed):
            with contextlib.suppress(OSError):
                if backup is not None:
                    os.replace(backup, target)
                else:
                    os.unlink(target)
        if isinstance(exc, OSError):
            failed = targets[len(placed)]
            raise InputError(f"{failed}: cannot write: {_os_reason(exc)}") from None
        raise
    finally:
        for _, backup in placed:
            if backup is not None:
                with contextlib.suppress(OSError):
                    os.unlink(backup)


def _link_new(tmp: Path, target: Path) -> None:
    """Put ``tmp`` at ``target`` only if nothing is there (no race with another writer)."""
    try:
        os.link(tmp, target)
    except FileExistsError:
        raise TargetExistsError(f"{target}: file exists (use --force to overwrite)") from None
    except OSError as exc:
        if exc.errno not in (errno.EPERM, errno.EOPNOTSUPP, errno.EXDEV, errno.EMLINK):
            raise
        # No hard links on this file system: check, then rename.
        if os.path.lexists(target):
            raise TargetExistsError(f"{target}: file exists (use --force to overwrite)") from None
        os.replace(tmp, target)
        return
    os.unlink(tmp)


def write_file(
    path: PathLike,
    writer: Writer,
    overwrite: bool,
    inputs: Iterable[PathLike | None] = (),
    option: str = "",
) -> Path:
    """Write one file atomically (see :func:`write_files`)."""
    return write_files([(path, writer)], overwrite, inputs, option)[0]


def write_bytes(path: PathLike, data: bytes, overwrite: bool = True) -> Path:
    """Write ``data`` to ``path`` atomically."""

    def writer(tmp: Path) -> None:
        with open(tmp, "wb") as fh:
            fh.write(data)

    return write_file(path, writer, overwrite)


def write_text(path: PathLike, text: str, overwrite: bool = True) -> Path:
    """Write UTF-8 ``text`` to ``path`` atomically."""
    return write_bytes(path, text.encode("utf-8"), overwrite)


def read_mat(path: PathLike) -> dict[str, Any]:
    """Read a MATLAB ``.mat`` file of the datasets (scipy.io.loadmat).

    Raises
    ------
    DatasetError
        One line naming the file, whatever is wrong with it (missing, truncated,
        corrupt compression, not a .mat file).
    """
    import scipy.io

    try:
        return dict(scipy.io.loadmat(path))
    except Exception as exc:  # MatReadError, zlib.error, OSError, ValueError, TypeError…
        reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise DatasetError(f"{os.fspath(path)}: not a readable .mat file ({reason})") from None
