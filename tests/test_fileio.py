"""Tests of the one file writer (issue 11, points 1, 2, 5, 10, 11 of its list).

Everything runs on files made here in a temporary folder: FIFOs with ``os.mkfifo``,
symlinks, folders. The only device touched is ``/dev/null``, and only to check that it
is *not* replaced (its mode is compared before and after).
"""

from __future__ import annotations

import errno
import os
import signal
import stat
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from brdfedit import fileio, merl
from brdfedit.errors import InputError

# A table small to build: constant, valid everywhere.
TABLE = merl.MerlBRDF(stored=np.full((3, *merl.SHAPE), 0.25))


def _payload(tmp: Path) -> None:
    tmp.write_bytes(b"new content")


def _listing(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir())


def test_new_file_written_whole_with_umask_mode(tmp_path: Path) -> None:
    old = os.umask(0o027)
    try:
        written = fileio.write_file(tmp_path / "a.bin", _payload, overwrite=False)
    finally:
        os.umask(old)
    assert written == tmp_path / "a.bin"
    assert written.read_bytes() == b"new content"
    assert stat.S_IMODE(written.stat().st_mode) == 0o640  # 0o666 & ~0o027
    assert _listing(tmp_path) == ["a.bin"]


def test_existing_file_kept_without_overwrite(tmp_path: Path) -> None:
    target = tmp_path / "a.bin"
    target.write_bytes(b"old")
    with pytest.raises(fileio.TargetExistsError, match="file exists"):
        fileio.write_file(target, _payload, overwrite=False)
    assert target.read_bytes() == b"old"
    assert _listing(tmp_path) == ["a.bin"]


def test_overwrite_replaces(tmp_path: Path) -> None:
    target = tmp_path / "a.bin"
    target.write_bytes(b"old")
    fileio.write_file(target, _payload, overwrite=True)
    assert target.read_bytes() == b"new content"


def test_fifo_refused_even_with_force(tmp_path: Path) -> None:
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    with pytest.raises(InputError, match="FIFO"):
        fileio.write_file(fifo, _payload, overwrite=True)
    assert stat.S_ISFIFO(fifo.lstat().st_mode)


def test_folder_refused_even_with_force(tmp_path: Path) -> None:
    (tmp_path / "sub").mkdir()
    with pytest.raises(InputError, match="folder"):
        fileio.write_file(tmp_path / "sub", _payload, overwrite=True)
    assert (tmp_path / "sub").is_dir()


def test_dev_null_is_not_replaced() -> None:
    before = os.stat(os.devnull).st_mode
    with pytest.raises(InputError, match="device"):
        fileio.check_target(os.devnull, force=True)
    assert os.stat(os.devnull).st_mode == before
    assert stat.S_ISCHR(before)


def test_device_kind_named(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    # A block device, emulated: the lstat of the target reports S_IFBLK.
    target = tmp_path / "disk"
    target.write_bytes(b"")
    real = Path.lstat

    def fake(self: Path) -> os.stat_result:
        st = real(self)
        if self == target:
            return os.stat_result((stat.S_IFBLK | 0o660, *st[1:]))
        return st

    monkeypatch.setattr(Path, "lstat", fake)
    with pytest.raises(InputError, match="a device"):
        fileio.check_target(target, force=True)


@pytest.mark.parametrize("kind", ["dangling", "loop", "to_folder", "to_fifo"])
def test_bad_symlinks_refused(tmp_path: Path, kind: str) -> None:
    link = tmp_path / "link"
    if kind == "dangling":
        link.symlink_to(tmp_path / "nowhere")
    elif kind == "loop":
        other = tmp_path / "other"
        link.symlink_to(other)
        other.symlink_to(link)
    elif kind == "to_folder":
        (tmp_path / "d").mkdir()
        link.symlink_to(tmp_path / "d")
    else:
        os.mkfifo(tmp_path / "p")
        link.symlink_to(tmp_path / "p")
    before = _listing(tmp_path)
    for force in (False, True):
        with pytest.raises(InputError, match="symlink"):
            fileio.write_file(link, _payload, overwrite=force)
    assert link.is_symlink()
    assert _listing(tmp_path) == before


def test_symlink_to_file_writes_the_file(tmp_path: Path) -> None:
    real = tmp_path / "real.bin"
    real.write_bytes(b"old")
    link = tmp_path / "link.bin"
    link.symlink_to(real)
    with pytest.raises(fileio.TargetExistsError):
        fileio.write_file(link, _payload, overwrite=False)
    fileio.write_file(link, _payload, overwrite=True)
    assert link.is_symlink()
    assert real.read_bytes() == b"new content"


def test_input_never_overwritten(tmp_path: Path) -> None:
    source = tmp_path / "m.binary"
    source.write_bytes(b"input")
    alias = tmp_path / "alias.png"
    os.link(source, alias)  # same inode, other name
    for target in (source, alias):
        with pytest.raises(InputError, match="also an input"):
            fileio.write_file(target, _payload, overwrite=True, inputs=[str(source)])
    assert source.read_bytes() == b"input"


@pytest.mark.parametrize("text", ["newdir/", ".", "..", "sub/."])
def test_folder_names_give_one_clear_error(tmp_path: Path, text: str) -> None:
    (tmp_path / "sub").mkdir()
    with pytest.raises(InputError, match="folder name"):
        fileio.check_target(f"{tmp_path}{os.sep}{text}", force=True)  # the slash kept


def test_missing_folder_and_file_as_folder(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="does not exist"):
        fileio.check_target(tmp_path / "no" / "a.bin", force=False)
    (tmp_path / "f").write_bytes(b"")
    with pytest.raises(InputError, match="not a folder"):
        fileio.check_target(tmp_path / "f" / "a.bin", force=False)


def test_longest_legal_name_works_and_longer_is_refused(tmp_path: Path) -> None:
    # The temporary name is short, so a 255-byte target name is writable.
    name = "m" * (fileio.MAX_NAME_BYTES - len(".binary")) + ".binary"
    assert len(name) == 255
    merl.write(tmp_path / name, TABLE, overwrite=False)
    assert (tmp_path / name).stat().st_size == merl.HEADER_BYTES + 8 * 3 * merl.N_ENTRIES
    with pytest.raises(InputError, match="too long"):
        merl.write(tmp_path / ("m" + name), TABLE, overwrite=False)
    assert _listing(tmp_path) == [name]


def test_failed_writer_leaves_nothing(tmp_path: Path) -> None:
    target = tmp_path / "a.bin"
    target.write_bytes(b"old")

    def broken(tmp: Path) -> None:
        tmp.write_bytes(b"half")
        raise OSError(28, "No space left on device")

    with pytest.raises(InputError, match="No space left"):
        fileio.write_file(target, broken, overwrite=True)
    assert target.read_bytes() == b"old"
    assert _listing(tmp_path) == ["a.bin"]


def test_interrupted_writer_leaves_nothing(tmp_path: Path) -> None:
    def interrupted(tmp: Path) -> None:
        tmp.write_bytes(b"half")
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        fileio.write_file(tmp_path / "a.bin", interrupted, overwrite=False)
    assert _listing(tmp_path) == []


def test_several_files_all_or_nothing(tmp_path: Path) -> None:
    def broken(tmp: Path) -> None:
        raise OSError(5, "Input/output error")

    with pytest.raises(InputError):
        fileio.write_files(
            [(tmp_path / "a.png", _payload), (tmp_path / "b.npy", broken)], overwrite=False
        )
    assert _listing(tmp_path) == []
    fileio.write_files([(tmp_path / "a.png", _payload), (tmp_path / "b.npy", _payload)], False)
    assert _listing(tmp_path) == ["a.png", "b.npy"]


def test_stale_temps_of_dead_processes_removed(tmp_path: Path) -> None:
    dead = subprocess.run(
        [sys.executable, "-c", "import os; print(os.getpid())"],
        capture_output=True,
        text=True,
        check=True,
    )
    dead_pid = int(dead.stdout)
    stale = tmp_path / f"{fileio.TEMP_PREFIX}{dead_pid}-0123abcd"
    stale.write_bytes(b"left by a killed run")
    live = tmp_path / f"{fileio.TEMP_PREFIX}{os.getpid()}-0123abcd"
    live.write_bytes(b"a write in progress")
    lookalike = tmp_path / f"{fileio.TEMP_PREFIX}{dead_pid}-notours"
    lookalike.write_bytes(b"not our pattern")
    recent = tmp_path / f"{fileio.TEMP_PREFIX}{dead_pid}-fedcba98"
    recent.write_bytes(b"maybe a writer in another pid namespace")
    old = time.time() - 2 * fileio.STALE_AGE_S
    for path in (stale, live, lookalike):
        os.utime(path, (old, old))
    fileio.write_file(tmp_path / "out.bin", _payload, overwrite=False)
    assert not stale.exists()
    assert live.exists() and lookalike.exists() and recent.exists()


def _merl_writer_script(target: Path) -> str:
    return (
        "import numpy as np, sys\n"
        "from brdfedit import merl, fileio, cli\n"
        "t = merl.MerlBRDF(stored=np.full((3, *merl.SHAPE), 0.5))\n"
        "def slow(tmp):\n"
        "    tmp.write_bytes(b'x' * 1000)\n"
        "    print('writing', flush=True)\n"
        "    import time; time.sleep(30)\n"
        "cli._install_handlers()\n"
        "try:\n"
        f"    fileio.write_file({str(target)!r}, slow, overwrite=False)\n"
        "except cli.Terminated:\n"
        "    sys.exit(143)\n"
        "except KeyboardInterrupt:\n"
        "    sys.exit(130)\n"
    )


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT])
def test_signal_during_write_removes_temp(tmp_path: Path, signum: int) -> None:
    target = tmp_path / "out.binary"
    proc = subprocess.Popen(
        [sys.executable, "-c", _merl_writer_script(target)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    assert proc.stdout is not None
    assert proc.stdout.readline().strip() == "writing"
    assert any(p.name.startswith(fileio.TEMP_PREFIX) for p in tmp_path.iterdir())
    proc.send_signal(signum)
    proc.wait(timeout=30)
    assert _listing(tmp_path) == []
    assert proc.returncode == {signal.SIGTERM: 143, signal.SIGINT: 130}[signum]


def test_sigkill_leftover_cleaned_by_next_write(tmp_path: Path) -> None:
    target = tmp_path / "out.binary"
    proc = subprocess.Popen(
        [sys.executable, "-c", _merl_writer_script(target)], stdout=subprocess.PIPE, text=True
    )
    assert proc.stdout is not None
    assert proc.stdout.readline().strip() == "writing"
    proc.kill()
    proc.wait(timeout=30)
    left = [p for p in tmp_path.iterdir() if p.name.startswith(fileio.TEMP_PREFIX)]
    assert len(left) == 1  # a SIGKILL cannot be caught
    old = time.time() - 2 * fileio.STALE_AGE_S
    os.utime(left[0], (old, old))  # as if the next run came a while later
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline and fileio._pid_alive(proc.pid):
        time.sleep(0.05)
    merl.write(target, TABLE, overwrite=False)
    assert _listing(tmp_path) == ["out.binary"]


def test_missing_folders_lists_what_to_make_and_makes_nothing(tmp_path: Path) -> None:
    assert fileio.missing_folders(tmp_path) == []
    nested = tmp_path / "a" / "b" / "c"
    missing = fileio.missing_folders(nested, option="--save-dir")
    assert missing == [tmp_path / "a", tmp_path / "a" / "b", nested]
    assert _listing(tmp_path) == []  # only checked
    created = fileio.create_folders(missing, option="--save-dir")
    assert created == missing
    assert nested.is_dir() and fileio.missing_folders(nested) == []
    # A failed command removes what it made; a folder someone filled meanwhile stays.
    (tmp_path / "a" / "keep.txt").write_text("x")
    fileio.remove_created_folders(created)
    assert _listing(tmp_path) == ["a"] and _listing(tmp_path / "a") == ["keep.txt"]


def test_folders_someone_else_made_are_used_and_never_removed(tmp_path: Path) -> None:
    nested = tmp_path / "a" / "b"
    missing = fileio.missing_folders(nested)
    (tmp_path / "a").mkdir()  # another process, between the check and the write
    created = fileio.create_folders(missing)
    assert created == [nested]
    fileio.remove_created_folders(created)
    assert _listing(tmp_path) == ["a"] and _listing(tmp_path / "a") == []


def test_write_files_makes_its_folders_and_removes_them_when_it_fails(tmp_path: Path) -> None:
    nested = tmp_path / "x" / "y"
    missing = fileio.missing_folders(nested, option="--save-dir")

    def broken(tmp: Path) -> None:
        raise OSError(errno.ENOSPC, "No space left on device")

    with pytest.raises(InputError, match="No space left"):
        fileio.write_files(
            [(nested / "a.bin", _payload), (nested / "b.bin", broken)],
            overwrite=False,
            folders=missing,
        )
    assert _listing(tmp_path) == []
    # A file in the way of a deeper folder: refused; the folder someone else made stays.
    (tmp_path / "p").mkdir()
    missing = fileio.missing_folders(tmp_path / "p" / "q" / "r")
    (tmp_path / "p" / "q").mkdir()
    (tmp_path / "p" / "q" / "r").write_text("in the way")
    with pytest.raises(InputError, match="a file is in the way"):
        fileio.write_files([(tmp_path / "p" / "q" / "r" / "f", _payload)], False, folders=missing)
    assert _listing(tmp_path / "p") == ["q"]
    written = fileio.write_files(
        [(nested / "a.bin", _payload)], False, folders=[tmp_path / "x", nested]
    )
    assert written == [nested / "a.bin"] and nested.is_dir()


def test_missing_folders_refuses_files_in_the_way(tmp_path: Path) -> None:
    (tmp_path / "file").write_text("x")
    with pytest.raises(InputError, match=r"^--save-dir .*file: is a file, not a folder$"):
        fileio.missing_folders(tmp_path / "file", option="--save-dir")
    with pytest.raises(InputError, match=r"file is a file, not a folder$"):
        fileio.missing_folders(tmp_path / "file" / "sub" / "deeper", option="--save-dir")
    (tmp_path / "dangling").symlink_to(tmp_path / "nowhere")
    with pytest.raises(InputError, match="dangling symlink"):
        fileio.missing_folders(tmp_path / "dangling" / "sub")
    os.mkfifo(tmp_path / "fifo")
    with pytest.raises(InputError, match="is a FIFO, not a folder"):
        fileio.missing_folders(tmp_path / "fifo")
    assert _listing(tmp_path) == ["dangling", "fifo", "file"]


def test_missing_folders_refuses_an_existing_folder_it_cannot_write(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # Tests may run as root, where a 0o555 folder is still writable: access() is faked.
    real = os.access
    monkeypatch.setattr(
        os, "access", lambda p, mode, **kw: False if Path(p) == tmp_path else real(p, mode, **kw)
    )
    with pytest.raises(
        InputError, match=r"^--plots .*: cannot write there: folder .* not writable$"
    ):
        fileio.missing_folders(tmp_path, option="--plots")
    with pytest.raises(InputError, match=r"cannot create it: folder .* is not writable$"):
        fileio.missing_folders(tmp_path / "new", option="--plots")


def test_missing_folders_names_a_read_only_file_system(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # --plots on a read-only file system said "permission denied" (issue 23).
    real_access, real_statvfs = os.access, os.statvfs

    class ReadOnly:
        f_flag = os.ST_RDONLY

    monkeypatch.setattr(
        os, "access", lambda p, m, **kw: False if Path(p) == tmp_path else real_access(p, m, **kw)
    )
    monkeypatch.setattr(
        os, "statvfs", lambda p: ReadOnly() if Path(p) == tmp_path else real_statvfs(p)
    )
    for folder in (tmp_path, tmp_path / "new" / "deeper"):
        with pytest.raises(InputError, match=r"folder .* is on a read-only file system$"):
            fileio.missing_folders(folder, option="--plots")
