"""Two brdfedit processes at once on one cache or one output (issue 17).

* Two ``space build`` processes into one empty cache folder: both succeed, the space
  is built once (the other waits for the build lock, then loads the cached file), and
  the folder holds one whole cached space and no temporary file.
* Two ``edit`` processes writing the same ``-o``: without ``--force`` one writes and the
  other refuses with one line; with ``--force`` both succeed and the file is one of
  the two results, whole. No temporary file is left either way. Each process is held
  just before it renames its finished temporary file into place until the other has
  got there too, so both have passed the early check that the output is free: the
  race is decided by the writer's rename alone.

The space is not really rebuilt here (that takes minutes): the two build processes
run ``brdfedit space build`` through a small script that replaces
:func:`brdfedit.space.build_space` by a copy of the already built space, which waits
until the other process has looked for the cached file too. So the second process is
sure to arrive while the first builds, and a build that does not wait for the lock
shows as a second build.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from brdfedit import config, merl, space
from brdfedit.material import Material

#: Longest a process may take on a loaded two-core machine, seconds.
PROCESS_TIMEOUT_S = 600

#: ``python BUILD_SCRIPT space build``: the command, its build replaced (see above).
BUILD_SCRIPT = textwrap.dedent(
    """
    import os
    import sys
    import time
    from pathlib import Path

    from brdfedit import cli, space

    BUILT = Path(os.environ["TEST_BUILT_SPACE"])
    BUILDS = Path(os.environ["TEST_BUILDS"])
    LOOKS = Path(os.environ["TEST_LOOKS"])
    real_load_cached = space._load_cached_file


    def load_cached(path):
        with LOOKS.open("a") as fh:
            fh.write(f"{os.getpid()}\\n")
        return real_load_cached(path)


    def build_space(progress=None):
        with BUILDS.open("a") as fh:
            fh.write(f"{os.getpid()}\\n")
        # Hold the build until the other process has looked for the cached file.
        deadline = time.monotonic() + 300.0
        while len(set(LOOKS.read_text().split())) < 2 and time.monotonic() < deadline:
            time.sleep(0.05)
        time.sleep(0.5)
        return space.Space.load(BUILT)


    space._load_cached_file = load_cached
    space.build_space = build_space
    sys.exit(cli.main(sys.argv[1:]))
    """
)


#: ``python EDIT_SCRIPT edit …``: the command, each process held at the commit of its
#: output (the rename into place) until the other has written its temporary file too.
EDIT_SCRIPT = textwrap.dedent(
    """
    import os
    import sys
    import time
    from pathlib import Path

    from brdfedit import cli, fileio

    ARRIVED = Path(os.environ["TEST_ARRIVED"])
    real_commit_all = fileio._commit_all


    def commit_all(*args, **kwargs):
        with ARRIVED.open("a") as fh:
            fh.write(f"{os.getpid()}\\n")
        deadline = time.monotonic() + 300.0
        while len(set(ARRIVED.read_text().split())) < 2 and time.monotonic() < deadline:
            time.sleep(0.02)
        return real_commit_all(*args, **kwargs)


    fileio._commit_all = commit_all
    sys.exit(cli.main(sys.argv[1:]))
    """
)


def _env(**extra: str) -> dict[str, str]:
    env = dict(os.environ)
    env[config.DATASETS_ENV] = str(config.datasets_dir())
    env.update(extra)
    return env


def _wait_all(procs: list[subprocess.Popen[str]]) -> list[tuple[int, str, str]]:
    results = []
    for proc in procs:
        out, err = proc.communicate(timeout=PROCESS_TIMEOUT_S)
        results.append((proc.returncode, out, err))
    return results


def test_two_space_builds_into_one_empty_cache(tmp_path: Path) -> None:
    # The real space (built or cached once for the session), saved apart from the user's
    # cache, which other runs may replace meanwhile.
    built = tmp_path / "built.npz"
    space.load_space().save(built)
    script = tmp_path / "build_once.py"
    script.write_text(BUILD_SCRIPT)
    cache = tmp_path / "cache"  # empty; made by the first process to need it
    builds, looks = tmp_path / "builds.txt", tmp_path / "looks.txt"
    looks.write_text("")
    env = _env(
        **{config.CACHE_ENV: str(cache)},
        TEST_BUILT_SPACE=str(built),
        TEST_BUILDS=str(builds),
        TEST_LOOKS=str(looks),
    )
    procs = [
        subprocess.Popen(
            [sys.executable, str(script), "space", "build"],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            env=env,
            cwd=tmp_path,
        )
        for _ in range(2)
    ]
    results = _wait_all(procs)
    for status, out, err in results:
        assert status == 0, err
        assert "entries" in out
    assert len(builds.read_text().split()) == 1  # one build; the other process waited
    assert len(set(looks.read_text().split())) == 2
    names = sorted(p.name for p in cache.iterdir())
    cached = [n for n in names if n.startswith("space-") and n.endswith(".npz")]
    assert len(cached) == 1 and set(names) == {cached[0], "space.lock"}, names
    # Whole: it loads, and holds the arrays of the space it was made from.
    with np.load(built) as want, np.load(cache / cached[0]) as got:
        assert set(got.files) == set(want.files)
        for name in want.files:
            if name != "meta":  # (it holds the cache key, which the script changes)
                np.testing.assert_array_equal(got[name], want[name], err_msg=name)


def _edit(folder: Path, script: Path, change: str, *more: str) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [
            sys.executable,
            str(script),
            "edit",
            "blue-fabric",
            "--set",
            f"glossy={change}",
            "-o",
            str(folder / "out.binary"),
            "--json",
            *more,
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=_env(TEST_ARRIVED=str(script.with_name("arrived.txt"))),
        cwd=folder,
    )


def _glossy_of(path: Path) -> float:
    table = merl.read(path)  # whole: the full MERL grid, or it does not read
    assert table.stored.shape == (3, *merl.SHAPE)
    return float(Material(source=table, name="out").attributes()["glossy"])


@pytest.mark.parametrize("force", [False, True], ids=["no-force", "force"])
def test_two_edits_racing_for_one_output(
    tmp_path: Path, tmp_path_factory: pytest.TempPathFactory, force: bool
) -> None:
    more = ("--force",) if force else ()
    helpers = tmp_path_factory.mktemp("edit-race")
    script = helpers / "edit_racing.py"
    script.write_text(EDIT_SCRIPT)
    # Two different edits (glossy up by 0.1 and by 0.3): the file shows whose it is.
    edits = [_edit(tmp_path, script, change, *more) for change in ("+0.1", "+0.3")]
    results = _wait_all(edits)
    arrived = script.with_name("arrived.txt")
    assert arrived.is_file(), results
    assert len(set(arrived.read_text().split())) == 2, results  # both got to the rename
    ok = [json.loads(out) for status, out, _ in results if status == 0]
    refused = [(status, out, err) for status, out, err in results if status != 0]
    if force:
        assert not refused, refused
        assert len(ok) == 2
    else:
        assert len(ok) == 1 and len(refused) == 1, results
        status, out, err = refused[0]
        assert status == 2 and out == "" and "Traceback" not in err
        assert len(err.strip().splitlines()) == 1 and "exists" in err, err
    assert [p.name for p in tmp_path.iterdir()] == ["out.binary"]  # no temporary file
    got = _glossy_of(tmp_path / "out.binary")
    reported = [float(r["after"]["attributes"]["glossy"]) for r in ok]
    # The file is one of the results, read back (the two lie about 0.2 apart).
    assert min(abs(got - g) for g in reported) <= 0.01, (got, reported)
    if force:
        assert abs(reported[0] - reported[1]) > 0.1
