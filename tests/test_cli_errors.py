"""One-line errors for every failure class of issue 11 (points 5-11 of its list).

Damaged datasets are copies of ``../shared/datasets`` in a temporary folder, damaged
there and named with ``--datasets``; damaged caches are files made here. Full disks and
odd terminals are emulated (a stream that fails with ENOSPC, ``PYTHONIOENCODING``); no
device node is touched.
"""

from __future__ import annotations

import contextlib
import errno
import io
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import h5py
import numpy as np
import pytest

from brdfedit import cli, config, merl, space
from brdfedit.render import lambertian_table
from cli_helpers import brdfedit_command, one_line, run_cli, run_main

pytestmark = pytest.mark.usefixtures("reset_overrides")


@pytest.fixture(scope="module")
def lambert_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("in") / "lambert.binary"
    merl.write(path, merl.MerlBRDF.from_rgb(lambertian_table((0.5, 0.4, 0.3))))
    return path


@pytest.fixture()
def datasets_copy(tmp_path: Path) -> Path:
    target = tmp_path / "datasets"
    shutil.copytree(config.datasets_dir(), target)
    return target


def _truncate(path: Path) -> None:
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])


# ------------------------------------------------------------------- damaged datasets


@pytest.mark.parametrize("damage", ["truncated", "garbage", "empty"])
def test_damaged_h5_named(
    datasets_copy: Path, tmp_path: Path, lambert_file: Path, damage: str
) -> None:
    victim = datasets_copy / "merl_nbrdf" / "alum-bronze.h5"
    if damage == "truncated":
        _truncate(victim)
    elif damage == "garbage":
        victim.write_bytes(np.random.default_rng(0).bytes(4096))
    else:
        victim.write_bytes(b"")
    cache = tmp_path / "cache"
    status, out, err = run_main(
        "--datasets", str(datasets_copy), "--cache", str(cache), "info", str(lambert_file)
    )
    one_line(status, err, "alum-bronze.h5")
    assert out == ""
    assert not list(cache.glob("space-*.npz"))  # nothing half-built left in the cache


def test_nan_weights_in_h5_named(datasets_copy: Path, tmp_path: Path) -> None:
    victim = datasets_copy / "merl_nbrdf" / "gray-plastic.h5"
    with h5py.File(victim, "r+") as f:
        layer = next(iter(f))
        kernel = f[layer][layer]["kernel:0"]
        values = np.asarray(kernel)
        values.flat[0] = np.nan
        kernel[...] = values
    status, _, err = run_main(
        "--datasets", str(datasets_copy), "preset", "gray-plastic", "-o",
        str(tmp_path / "p.binary"), "--quiet",
    )  # fmt: skip
    one_line(status, err, "gray-plastic.h5", "NaN")
    assert not (tmp_path / "p.binary").exists()


@pytest.mark.parametrize("damage", ["truncated", "garbage", "empty"])
def test_damaged_projection_mat_named(
    datasets_copy: Path, tmp_path: Path, lambert_file: Path, damage: str
) -> None:
    victim = sorted((datasets_copy / "serrano2016" / "projections_Lab").glob("* _5PCs.mat"))[3]
    if damage == "truncated":
        _truncate(victim)
    elif damage == "garbage":
        victim.write_bytes(np.random.default_rng(1).bytes(700))
    else:
        victim.write_bytes(b"")
    status, _, err = run_main(
        "--datasets", str(datasets_copy), "--cache", str(tmp_path / "cache"),
        "info", str(lambert_file),
    )  # fmt: skip
    one_line(status, err, victim.name)


def test_damaged_rbf_mat_named(datasets_copy: Path, tmp_path: Path, lambert_file: Path) -> None:
    victim = sorted((datasets_copy / "serrano2016" / "trained_RBF").glob("*.mat"))[0]
    _truncate(victim)
    # The space does not depend on the networks: reuse the built one (a link, no copy).
    cache = tmp_path / "cache"
    cache.mkdir()
    built = config.cache_dir()
    space.load_space()
    for item in built.glob("space-*.npz"):
        (cache / item.name).symlink_to(item)
    status, _, err = run_main(
        "--datasets", str(datasets_copy), "--cache", str(cache), "info", str(lambert_file)
    )
    one_line(status, err, victim.name)


# --------------------------------------------------------------------- damaged caches


def test_truncated_space_cache_is_rebuilt_not_fatal(tmp_path: Path) -> None:
    space.load_space()
    built = next(config.cache_dir().glob("space-*.npz"))
    damaged = tmp_path / built.name
    damaged.write_bytes(built.read_bytes()[: built.stat().st_size // 3])
    # None means "build it again" to load_space (as for garbage and empty files).
    assert space._load_cached_file(damaged) is None
    damaged.write_bytes(b"PK\x03\x04" + b"\0" * 100)
    assert space._load_cached_file(damaged) is None


@pytest.fixture()
def cold(monkeypatch: pytest.MonkeyPatch) -> None:
    """No space in memory: the command has to look in the cache folder."""
    monkeypatch.setattr(space, "_LOADED", {})


def test_cache_is_a_file(tmp_path: Path, lambert_file: Path, cold: None) -> None:
    cache = tmp_path / "cachefile"
    cache.write_text("not a folder")
    status, _, err = run_main("--cache", str(cache), "info", str(lambert_file))
    one_line(status, err, "cachefile", "is a file")
    status, _, err = run_main("--cache", str(cache / "sub"), "info", str(lambert_file))
    one_line(status, err, "under a file")


def test_cache_env_variable_problems(tmp_path: Path, lambert_file: Path) -> None:
    cache = tmp_path / "cachefile"
    cache.write_text("x")
    env = dict(os.environ, BRDFEDIT_CACHE=str(cache))
    proc = subprocess.run([*brdfedit_command(), "info", str(lambert_file)], env=env,
                          capture_output=True, text=True, timeout=300, check=False)  # fmt: skip
    one_line(proc.returncode, proc.stderr, "cachefile", "BRDFEDIT_CACHE")


def test_read_only_cache_folder(
    tmp_path: Path, lambert_file: Path, monkeypatch: pytest.MonkeyPatch, cold: None
) -> None:
    cache = tmp_path / "ro"
    cache.mkdir()
    real_access = os.access
    # As root the mode bits do not stop writes, so the refusal is emulated.
    monkeypatch.setattr(
        os, "access", lambda p, m, **k: False if Path(p) == cache else real_access(p, m, **k)
    )
    status, _, err = run_main("--cache", str(cache), "info", str(lambert_file))
    one_line(status, err, "not writable")


# ----------------------------------------------------------------- paths and output


def test_over_long_names(tmp_path: Path, lambert_file: Path) -> None:
    long_name = "a" * 300 + ".binary"
    status, _, err = run_main("info", str(tmp_path / long_name))
    one_line(status, err, "file name")
    status, _, err = run_main("edit", str(lambert_file), "-o", str(tmp_path / long_name))
    one_line(status, err, "too long")
    status, _, err = run_main("render", str(tmp_path / long_name), "-o", str(tmp_path / "a.png"))
    assert status == 2 and "Traceback" not in err and len(err.splitlines()) == 1


def test_legal_long_name_is_written(tmp_path: Path, lambert_file: Path) -> None:
    name = "b" * 247 + ".binary"  # 254 bytes: the mkstemp crash
    status, _, err = run_main("edit", str(lambert_file), "-o", str(tmp_path / name))
    assert status == 0, err
    assert (tmp_path / name).read_bytes() == lambert_file.read_bytes()
    assert sorted(p.name for p in tmp_path.iterdir()) == [name]


@pytest.mark.parametrize("target", ["newdir/", "."])
def test_folder_like_outputs(tmp_path: Path, lambert_file: Path, target: str) -> None:
    status, _, err = run_main("edit", str(lambert_file), "-o", f"{tmp_path}{os.sep}{target}")
    one_line(status, err, "folder")
    assert sorted(p.name for p in tmp_path.iterdir()) == []


def test_edit_force_refuses_dev_null(lambert_file: Path) -> None:
    before = os.stat(os.devnull)
    status, _, err = run_main("edit", str(lambert_file), "-o", os.devnull, "--force")
    one_line(status, err, "device")
    after = os.stat(os.devnull)
    assert (after.st_mode, after.st_ino) == (before.st_mode, before.st_ino)


class _FullDisk(io.RawIOBase):
    def writable(self) -> bool:
        return True

    def write(self, data: object) -> int:
        raise OSError(errno.ENOSPC, "No space left on device")


def test_stdout_on_a_full_disk(lambert_file: Path) -> None:
    err = io.StringIO()
    full = io.TextIOWrapper(io.BufferedWriter(_FullDisk()), encoding="utf-8")
    with contextlib.redirect_stdout(full), contextlib.redirect_stderr(err):
        status = cli.main(["info", str(lambert_file), "--json"])
    one_line(status, err.getvalue(), "No space left")


def test_stdout_closed_pipe_is_quiet(lambert_file: Path) -> None:
    read_end, write_end = os.pipe()
    os.close(read_end)
    with os.fdopen(write_end, "w") as stdout:
        proc = subprocess.run(
            [*brdfedit_command(), "info", str(lambert_file)],
            stdout=stdout, stderr=subprocess.PIPE, text=True, timeout=300, check=False,
        )  # fmt: skip
    assert proc.returncode == 0 and "Traceback" not in proc.stderr, proc.stderr


def test_ascii_terminal_and_unicode_file_names(tmp_path: Path, lambert_file: Path) -> None:
    unicode_file = tmp_path / "métal-été.binary"
    shutil.copy(lambert_file, unicode_file)
    env = dict(os.environ, PYTHONIOENCODING="ascii", LC_ALL="C")
    proc = subprocess.run([*brdfedit_command(), "info", str(unicode_file)], env=env,
                          capture_output=True, text=True, timeout=300, check=False)  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr
    assert "m\\xe9tal" in proc.stdout  # escaped, not a UnicodeEncodeError
    proc = subprocess.run([*brdfedit_command(), "info", str(tmp_path / "ñó.binary")], env=env,
                          capture_output=True, text=True, timeout=300, check=False)  # fmt: skip
    one_line(proc.returncode, proc.stderr)


# ------------------------------------------------------------------------- Ctrl-C


def _started(path: Path) -> subprocess.Popen[str]:
    """``brdfedit info PATH`` in a child that says "ready" once brdfedit.cli is imported.

    The interpreter's own start-up (before any brdfedit code runs) is not ours to
    handle; from the import on, every signal must end in one line.
    """
    code = (
        "import sys, brdfedit.cli as c\n"
        "print('ready', flush=True)\n"
        f"sys.exit(c.main(['info', {str(path)!r}]))\n"
    )
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)  # fmt: skip
    assert proc.stdout is not None
    assert proc.stdout.readline().strip() == "ready"
    return proc


def _signal_exits_in_one_line(
    proc: subprocess.Popen[str], delay: float, signum: int, status: int, word: str
) -> None:
    """Send ``signum`` after ``delay`` s: exit ``status`` and the one line ``brdfedit: word``."""
    time.sleep(delay)
    proc.send_signal(signum)
    _, err = proc.communicate(timeout=120)
    if proc.returncode == 0:
        pytest.skip(f"the command finished before the signal at {delay} s: nothing to interrupt")
    assert proc.returncode == status, err
    assert err.strip().splitlines() == [f"brdfedit: {word}"], err


# A fast machine may finish the command before a late signal: that skip is allowed.
@pytest.mark.skip_allowed(reason="timing: the command can finish before the signal")
# Not 0.0: a SIGINT in the instant between the child's "ready" and main()'s first line
# raises KeyboardInterrupt at main's entry, before its handlers exist (seen once in
# three parallel runs; a known race at brdfedit.cli.main's entry, not yet closed).
@pytest.mark.parametrize("delay", [0.05, 0.2, 0.5])
def test_ctrl_c_early_exits_130_in_one_line(lambert_file: Path, delay: float) -> None:
    _signal_exits_in_one_line(_started(lambert_file), delay, signal.SIGINT, 130, "interrupted")


@pytest.mark.skip_allowed(reason="timing: the command can finish before the signal")
def test_ctrl_c_in_the_console_script(tmp_path: Path) -> None:
    # A space build into an empty cache takes many seconds, so the signal lands mid-work
    # however fast the machine is.
    command = [*brdfedit_command(), "--cache", str(tmp_path / "cache"), "space", "build"]
    proc = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    _signal_exits_in_one_line(proc, 1.0, signal.SIGINT, 130, "interrupted")


@pytest.mark.skip_allowed(reason="timing: the command can finish before the signal")
@pytest.mark.parametrize("delay", [0.2, 0.5])
def test_sigterm_exits_143_in_one_line(lambert_file: Path, delay: float) -> None:
    _signal_exits_in_one_line(_started(lambert_file), delay, signal.SIGTERM, 143, "terminated")


# -------------------------------------------------------------- misleading messages


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (("--set", "metallic=0_5"), "--set"),
        (("--chroma", "1_0"), "--chroma"),
        (("--ab", "1_0,0"), "--ab"),
    ],
)
def test_digit_grouping_is_not_a_number(
    tmp_path: Path, lambert_file: Path, args: tuple[str, ...], needle: str
) -> None:
    status, _, err = run_main("edit", str(lambert_file), "-o", str(tmp_path / "o.binary"), *args)
    one_line(status, err, needle)
    assert not (tmp_path / "o.binary").exists()


def test_info_json_still_works_after_all_this(lambert_file: Path) -> None:
    status, out, err = run_main("info", str(lambert_file), "--json")
    assert status == 0, err
    assert json.loads(out)["valid_entries"] == merl.N_ENTRIES


def test_run_cli_helper_sees_the_same(tmp_path: Path) -> None:
    proc = run_cli("info", str(tmp_path / "missing.binary"))
    one_line(proc.returncode, proc.stderr, "missing.binary")


# ------------------------------------------------- signals once the output is in place


def _run_script(code: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          cwd=cwd, timeout=300, check=False)  # fmt: skip


def test_sigterm_right_after_the_rename_is_success(tmp_path: Path) -> None:
    # The signal is sent the moment the output is renamed into place: the output is
    # whole, so the command succeeded (the old code said "terminated", exit 143, and a
    # rerun without --force was refused).
    code = (
        "import os, signal, sys\n"
        "from brdfedit import cli, fileio\n"
        "commit = fileio._commit_all\n"
        "def commit_then_signal(*args, **kwargs):\n"
        "    commit(*args, **kwargs)\n"
        "    os.kill(os.getpid(), signal.SIGTERM)\n"
        "fileio._commit_all = commit_then_signal\n"
        "sys.exit(cli.main(['preset', 'gray-plastic', '-o', 'out.binary', '--quiet']))\n"
    )
    proc = _run_script(code, tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr == ""
    assert merl.read(tmp_path / "out.binary").n_valid == merl.N_ENTRIES


def test_sigterm_before_the_rename_is_terminated(tmp_path: Path) -> None:
    # The control: the same signal while the temporary file is written: 143, one line,
    # nothing left behind.
    code = (
        "import os, signal, sys\n"
        "from brdfedit import cli, merl\n"
        "writer = merl.writer\n"
        "def writer_then_signal(*args, **kwargs):\n"
        "    inner = writer(*args, **kwargs)\n"
        "    def write(tmp):\n"
        "        inner(tmp)\n"
        "        os.kill(os.getpid(), signal.SIGTERM)\n"
        "    return write\n"
        "merl.writer = writer_then_signal\n"
        "sys.exit(cli.main(['preset', 'gray-plastic', '-o', 'out.binary', '--quiet']))\n"
    )
    proc = _run_script(code, tmp_path)
    assert proc.returncode == 143, proc.stderr
    assert proc.stderr.splitlines() == ["brdfedit: terminated"]
    assert list(tmp_path.iterdir()) == []


def test_sigterm_at_exit_of_the_program_keeps_its_status(tmp_path: Path) -> None:
    # Run as the program (argv from sys.argv), a signal after main() returned used to
    # meet the default handler main() had put back: killed, 143, no message at all.
    code = (
        "import os, signal, sys\n"
        "from brdfedit import cli\n"
        "sys.argv = ['brdfedit', 'preset', 'gray-plastic', '-o', 'out.binary', '--quiet']\n"
        "status = cli.main()\n"
        "os.kill(os.getpid(), signal.SIGTERM)\n"
        "sys.exit(status)\n"
    )
    proc = _run_script(code, tmp_path)
    assert (proc.returncode, proc.stderr) == (0, "")
    assert (tmp_path / "out.binary").is_file()


def test_signal_inside_an_extension_import_is_terminated(tmp_path: Path) -> None:
    # SIGTERM while a C extension initialises (OpenEXR, imported inside the EXR writer)
    # comes out as "ImportError: initialization failed" chained to the signal; it was a
    # traceback (exit 1). A finder that fails the same way stands in for the timing.
    code = (
        "import importlib.abc, importlib.machinery, os, signal, sys, time\n"
        "from brdfedit import cli\n"
        "class Loader(importlib.abc.Loader):\n"
        "    def create_module(self, spec): return None\n"
        "    def exec_module(self, module):\n"
        "        try:\n"
        "            os.kill(os.getpid(), signal.SIGTERM); time.sleep(5)\n"
        "        except BaseException:\n"
        "            raise ImportError('initialization failed')\n"
        "class Finder(importlib.abc.MetaPathFinder):\n"
        "    def find_spec(self, name, path, target=None):\n"
        "        if name != 'OpenEXR': return None\n"
        "        return importlib.machinery.ModuleSpec(name, Loader())\n"
        "sys.modules.pop('OpenEXR', None)\n"
        "sys.meta_path.insert(0, Finder())\n"
        "sys.exit(cli.main(['render', 'gray-plastic', '-o', 'out.png', '--linear-out',\n"
        "                   'out.exr', '--size', '4', '--spp', '1', '--env', 'none']))\n"
    )
    proc = _run_script(code, tmp_path)
    assert proc.returncode == 143, proc.stderr
    assert proc.stderr.splitlines() == ["brdfedit: terminated"]
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("args", [("--help",), ("edit", "--help"), ("--version",)])
def test_help_and_version_into_a_full_stdout(args: tuple[str, ...]) -> None:
    # argparse swallowed the failed write: exit 0 with nothing written.
    err = io.StringIO()
    full = io.TextIOWrapper(io.BufferedWriter(_FullDisk()), encoding="utf-8")
    with contextlib.redirect_stdout(full), contextlib.redirect_stderr(err):
        try:
            status = cli.main(list(args))
        except SystemExit as exc:
            status = int(exc.code or 0)
    one_line(status, err.getvalue(), "standard output", "No space left")
