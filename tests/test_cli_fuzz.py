"""A property-based fuzz test of the command line (issue 11, "What to build" 4).

Hypothesis draws argument vectors for ``info``, ``preset``, ``edit`` and ``render``
(options of each command with valid, extreme and garbage values, and stray tokens) and
the files they name: valid MERL tables, tables mutated byte-wise (truncated, extended,
header or values overwritten, NaN/Inf, DBL_MAX, all negative), empty files, garbage,
folders, FIFOs, dangling and looping symlinks, over-long names. Every case runs in
process through :func:`brdfedit.cli.main`.

Property: no exception escapes (argparse's ``SystemExit`` aside), the exit status is 0,
2 or 130, an error is one line on stderr, no RuntimeWarning is raised, and no
temporary file is left behind.

Budget: ``max_examples=150`` (derandomised, so every run checks the same cases), no
deadline; the commands that build or fit (``space build``, ``functionals``, ``gui``)
and the global ``--cache``/``--datasets`` (a new cache would rebuild the space) are
left out.
"""

from __future__ import annotations

import contextlib
import io
import os
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from brdfedit import cli, fileio, hull, merl, space
from brdfedit.functionals import ATTRIBUTES
from brdfedit.render import lambertian_table

FUZZ_EXAMPLES = 150
N_VALUES = 3 * merl.N_ENTRIES

# ------------------------------------------------------------------------ the files


def _valid_bytes() -> bytes:
    table = merl.MerlBRDF.from_rgb(lambertian_table((0.5, 0.3, 0.2)))
    header = np.array(merl.SHAPE, dtype="<i4").tobytes()
    return header + np.ascontiguousarray(table.stored, dtype="<f8").tobytes()


VALID = _valid_bytes()


def _mutated(kind: str, where: int, value: float) -> bytes:
    data = bytearray(VALID)
    offset = merl.HEADER_BYTES + 8 * (where % N_VALUES)
    if kind == "truncate":
        return bytes(data[: where % len(data)])
    if kind == "extend":
        return bytes(data) + b"\0" * (1 + where % 64)
    if kind == "header":
        data[(where % 3) * 4 : (where % 3) * 4 + 4] = np.array([where % 400 - 10], "<i4").tobytes()
        return bytes(data)
    if kind == "value":
        data[offset : offset + 8] = np.array([value], "<f8").tobytes()
        return bytes(data)
    if kind == "scale":
        stored = np.frombuffer(VALID, "<f8", offset=merl.HEADER_BYTES) * value
        return VALID[: merl.HEADER_BYTES] + np.nan_to_num(stored).astype("<f8").tobytes()
    raise AssertionError(kind)


_DOUBLES = st.one_of(
    st.sampled_from([np.nan, np.inf, -np.inf, np.finfo(float).max, -1.0, 0.0, 1e-300, 1e30]),
    st.floats(allow_nan=False, allow_infinity=False, width=64),
)

_FILE = st.one_of(
    st.just(("valid", b"")),
    st.tuples(
        st.sampled_from(["truncate", "extend", "header", "value", "scale"]),
        st.integers(0, 1 << 40),
        _DOUBLES,
    ).map(lambda t: ("bytes", _mutated(*t))),
    st.binary(max_size=64).map(lambda b: ("bytes", b)),
    st.sampled_from(["folder", "fifo", "dangling", "loop", "missing", "long", "preset"]).map(
        lambda k: (k, b"")
    ),
)


def _make(folder: Path, index: int, spec: tuple[str, bytes], suffix: str) -> str:
    """Make the file ``spec`` describes in ``folder``; return the path to pass."""
    kind, data = spec
    path = folder / f"f{index}{suffix}"
    if kind == "valid":
        path.write_bytes(VALID)
    elif kind == "bytes":
        path.write_bytes(data)
    elif kind == "folder":
        path.mkdir()
    elif kind == "fifo":
        os.mkfifo(path)
    elif kind == "dangling":
        path.symlink_to(folder / "nowhere")
    elif kind == "loop":
        other = folder / f"loop{index}"
        path.symlink_to(other)
        other.symlink_to(path)
    elif kind == "long":
        return str(folder / ("x" * 300 + suffix))
    elif kind == "preset":
        return "gray-plastic"
    return str(path)


# ---------------------------------------------------------------- the arguments

_NUMBER_WORDS = ["0", "1", "-1", "0.5", "1e308", "-1e308", "nan", "inf", "1_0", "0x1", "",
                 "1e6", "100", "-5", "  2 ", "abc"]  # fmt: skip
_NUMBERS = st.one_of(
    st.sampled_from(_NUMBER_WORDS),
    st.floats(-1e3, 1e3, allow_nan=False).map(lambda v: f"{v:.3g}"),
)
_AB = st.one_of(st.tuples(_NUMBERS, _NUMBERS).map(",".join), _NUMBERS)
_SET = st.tuples(
    st.sampled_from([*ATTRIBUTES, "shiny", ""]),
    st.sampled_from(["=", "", "=="]),
    st.one_of(_NUMBERS, _NUMBERS.map(lambda v: "+" + v)),
).map("".join)
_SIZE = st.sampled_from(["1", "8", "16", "0", "-5x5", "8x4", "9000", "x", "4x", "16X16"])
_LIGHT = st.one_of(
    st.sampled_from(["0,0,1", "0,0,1:1e308", "0,0,0", "1,2", "-1,1,1:2", "0,0,1:-1", "a,b,c"]),
    st.tuples(_NUMBERS, _NUMBERS, _NUMBERS).map(",".join),
)
_STRAY = st.sampled_from(["--bogus", "-x", "--", "-", "--json", "--force", "extra", "--help"])

EDIT_OPTIONS = st.one_of(
    st.tuples(st.just("--set"), _SET),
    st.tuples(st.just("--hold"), st.sampled_from([*ATTRIBUTES[:4], "shiny"])),
    st.tuples(st.just("--ab"), _AB),
    st.tuples(st.just("--chroma"), _NUMBERS),
    st.tuples(st.just("--json")),
    st.tuples(st.just("--force")),
    st.tuples(_STRAY),
)
RENDER_OPTIONS = st.one_of(
    st.tuples(st.just("--size"), _SIZE),
    st.tuples(st.just("--spp"), st.sampled_from(["1", "2", "0", "-1", "x"])),
    st.tuples(st.just("--light"), _LIGHT),
    st.tuples(st.just("--env"), st.sampled_from(["none", "studio", "furnace", "bogus", "x.hdr"])),
    st.tuples(st.just("--mesh"), st.sampled_from(["sphere", "teapot", "cube", "x.obj"])),
    st.tuples(st.just("--exposure"), _NUMBERS),
    st.tuples(st.just("--fov"), _NUMBERS),
    st.tuples(st.just("--azimuth"), _NUMBERS),
    st.tuples(st.just("--camera"), st.sampled_from(["ortho", "perspective", "fisheye"])),
    st.tuples(st.just("--tonemap"), st.sampled_from(["filmic", "linear", "gamma"])),
    st.tuples(st.just("--no-background")),
    st.tuples(st.just("--force")),
    st.tuples(_STRAY),
)
# "out" (a new file) three times as often: the successful paths get their share.
_OUTPUT_NAME = st.sampled_from(["out", "out", "out", "existing", "input", "folder/", ".", "fifo",
                                "missing-dir/out", "long", "dangling"])  # fmt: skip


@st.composite
def invocation(draw: st.DrawFn) -> dict[str, Any]:
    """A command, its input file spec, an output kind and its options."""
    command = draw(st.sampled_from(["info", "preset", "edit", "render", "space", "junk"]))
    options: list[tuple[str, ...]]
    if command == "edit":
        options = draw(st.lists(EDIT_OPTIONS, max_size=3))
    elif command == "render":
        # Small and quick unless the fuzz says otherwise.
        options = [("--size", "8"), ("--spp", "1"), ("--env", "none")]
        options += draw(st.lists(RENDER_OPTIONS, max_size=3))
    elif command == "info":
        options = draw(st.lists(st.sampled_from([("--json",), ("--bogus",), ("extra",)]),
                                max_size=2))  # fmt: skip
    elif command == "preset":
        options = draw(st.lists(st.sampled_from([("--list",), ("--force",), ("--quiet",),
                                                 ("-o",)]), max_size=2))  # fmt: skip
    elif command == "space":
        options = [draw(st.sampled_from([("report", "--bogus"), ("frobnicate",), ()]))]
    else:
        options = []
    return {
        "command": command,
        "input": draw(_FILE),
        "output": draw(_OUTPUT_NAME),
        "options": options,
        "linear": draw(st.sampled_from([None, "lin.npy", "lin.exr", "lin.txt", "input"])),
    }


def _argv(case: dict[str, Any], folder: Path) -> list[str]:
    command = case["command"]
    suffix = {"render": ".binary", "edit": ".binary"}.get(command, ".binary")
    source = _make(folder, 0, case["input"], suffix)
    out_kind = case["output"]
    out_suffix = ".png" if command == "render" else ".binary"
    outputs = {
        "out": str(folder / f"out{out_suffix}"),
        "existing": str(folder / f"existing{out_suffix}"),
        "input": source,
        "folder/": f"{folder}{os.sep}sub{os.sep}",
        ".": ".",
        "fifo": str(folder / f"pipe{out_suffix}"),
        "missing-dir/out": str(folder / "missing" / f"out{out_suffix}"),
        "long": str(folder / ("y" * 260 + out_suffix)),
        "dangling": str(folder / f"dangling{out_suffix}"),
    }
    (folder / f"existing{out_suffix}").write_bytes(b"existing")
    (folder / "sub").mkdir()
    os.mkfifo(folder / f"pipe{out_suffix}")
    (folder / f"dangling{out_suffix}").symlink_to(folder / "gone")
    flat = [item for option in case["options"] for item in option]
    if command == "info":
        return ["info", source, *flat]
    if command == "preset":
        flat = [outputs[out_kind] if item == "-o" else item for item in flat]
        if "-o" in [o[0] for o in case["options"]]:
            return ["preset", "gray-plastic", "-o", outputs[out_kind], "--quiet"]
        return ["preset", *flat] if "--list" in flat else ["preset", "nonexistent", *flat]
    if command == "edit":
        return ["edit", source, "-o", outputs[out_kind], *flat]
    if command == "render":
        argv = ["render", source, "-o", outputs[out_kind], *flat]
        if case["linear"] is not None:
            linear = source if case["linear"] == "input" else str(folder / case["linear"])
            argv += ["--linear-out", linear]
        return argv
    if command == "space":
        return ["space", *flat]
    return ["junk", source]


def _snapshot(folder: Path) -> dict[str, bytes | None]:
    """Contents of the regular files (None for anything else) under ``folder``."""
    out: dict[str, bytes | None] = {}
    for path in folder.rglob("*"):
        if path.is_symlink() or not path.is_file():
            out[str(path)] = None
        else:
            out[str(path)] = path.read_bytes()
    return out


@pytest.fixture(scope="module")
def warm() -> None:
    """Space and normalisation loaded once (the fuzz measures the CLI, not a build)."""
    space.load_space()
    hull.load_normalisation()


_FUZZ = settings(
    max_examples=FUZZ_EXAMPLES,
    deadline=None,
    derandomize=True,
    suppress_health_check=[
        HealthCheck.function_scoped_fixture,
        HealthCheck.too_slow,
        HealthCheck.data_too_large,
    ],
)


@_FUZZ
@given(case=invocation())
def test_cli_never_crashes(
    warm: None, tmp_path_factory: pytest.TempPathFactory, case: dict[str, Any]
) -> None:
    folder = tmp_path_factory.mktemp("fuzz")
    argv = _argv(case, folder)
    before = _snapshot(folder)
    out, err = io.StringIO(), io.StringIO()
    cwd = os.getcwd()
    os.chdir(folder)  # "." and relative names stay in the temporary folder
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error", RuntimeWarning)
            with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
                try:
                    status = cli.main(argv)
                except SystemExit as exc:  # argparse: --help, usage errors
                    status = int(exc.code or 0)
    finally:
        os.chdir(cwd)
    event(f"{case['command']} exit {status}")
    stderr = err.getvalue()
    assert status in (0, 2, 130), (argv, status, stderr)
    assert "Traceback" not in stderr, (argv, stderr)
    if status == 2:
        assert len(stderr.strip().splitlines()) == 1, (argv, stderr)
    after = _snapshot(folder)
    left = [p for p in after if Path(p).name.startswith(fileio.TEMP_PREFIX)]
    assert not left, (argv, left)
    if status != 0:
        # A failed command writes nothing and changes nothing.
        assert after == before, (argv, set(after) ^ set(before))


# ===================================================== issue 23: the hostile classes
#
# Each class is sampled with a fixed seed (random.Random(SEED)), so every run checks the
# same cases; together they take about a minute on two cores. Property, as above: exit 0
# or 2 (130/143 for a signal that arrived before the output was in place), at most one
# line on stderr, no temporary file, and nothing written by a run that failed.

SEED = 23


def _run_quietly(argv: list[str]) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            try:
                status = cli.main(argv)
            except SystemExit as exc:
                status = int(exc.code or 0)
    return status, out.getvalue(), err.getvalue()


def _temps(folder: Path) -> list[Path]:
    return [p for p in folder.rglob("*") if p.name.startswith(fileio.TEMP_PREFIX)]


# ------------------------------------------------- signals during every writer


#: Where in the write the signal is sent, and whether the output is in place by then.
_SIGNAL_POINTS = {
    "temporary file made": False,
    "file fsynced": False,
    "before the renames": True,  # held back until the renames are done
    "OpenEXR import": False,
    "after the renames": True,
    "folder fsynced": True,
    "summary printed": True,
}


def _writer_argv(kind: str, folder: Path, source: Path) -> tuple[list[str], list[Path]]:
    if kind == "preset":
        out = folder / "p.binary"
        return ["preset", "gray-plastic", "-o", str(out), "--quiet"], [out]
    if kind == "edit":
        out = folder / "e.binary"
        return ["edit", str(source), "--chroma", "0.5", "-o", str(out)], [out]
    png, linear = folder / "r.png", folder / f"r{'.exr' if kind == 'render exr' else '.npy'}"
    return ["render", str(source), "-o", str(png), "--linear-out", str(linear), "--size", "4",
            "--spp", "1", "--env", "none", "--quiet"], [png, linear]  # fmt: skip


def _signal_at(point: str, signum: int, monkeypatch: pytest.MonkeyPatch) -> None:
    """Make the write send ``signum`` to this process at ``point``."""
    import builtins
    import importlib.abc
    import importlib.machinery
    import signal as signal_module
    import sys

    def send() -> None:
        os.kill(os.getpid(), signum)

    def once(original: Any, before: bool, only: Any = None) -> Any:
        fired: list[bool] = []

        def wrapped(*args: Any, **kwargs: Any) -> Any:
            hit = not fired and (only is None or only(*args, **kwargs))
            if hit and before:
                fired.append(True)
                send()
            result = original(*args, **kwargs)
            if hit and not before:
                fired.append(True)
                send()
            return result

        return wrapped

    if point == "temporary file made":
        monkeypatch.setattr(fileio, "_make_temp", once(fileio._make_temp, before=False))
    elif point == "file fsynced":
        only = lambda path, directory=False: not directory  # noqa: E731
        monkeypatch.setattr(fileio, "_fsync_path", once(fileio._fsync_path, False, only))
    elif point == "before the renames":
        monkeypatch.setattr(fileio, "_commit_all", once(fileio._commit_all, before=True))
    elif point == "after the renames":
        monkeypatch.setattr(fileio, "_commit_all", once(fileio._commit_all, before=False))
    elif point == "folder fsynced":
        only = lambda path, directory=False: directory  # noqa: E731
        monkeypatch.setattr(fileio, "_fsync_path", once(fileio._fsync_path, False, only))
    elif point == "summary printed":
        monkeypatch.setattr(builtins, "print", once(builtins.print, before=True))
    elif point == "OpenEXR import":
        # A C extension that a signal interrupts while it initialises fails as
        # "ImportError: initialization failed", chained to the signal.
        class Loader(importlib.abc.Loader):
            def create_module(self, spec: Any) -> None:
                return None

            def exec_module(self, module: Any) -> None:
                try:
                    send()
                    signal_module.pthread_kill(signal_module.pthread_self(), 0)
                    for _ in range(10**6):
                        pass
                except BaseException:
                    raise ImportError("initialization failed") from None

        class Finder(importlib.abc.MetaPathFinder):
            def find_spec(self, name: str, path: Any, target: Any = None) -> Any:
                return importlib.machinery.ModuleSpec(name, Loader()) if name == "OpenEXR" else None

        monkeypatch.delitem(sys.modules, "OpenEXR", raising=False)
        monkeypatch.setattr(sys, "meta_path", [Finder(), *sys.meta_path])
    else:
        raise AssertionError(point)


def _signal_cases(n: int) -> list[tuple[str, str, int]]:
    import random
    import signal as signal_module

    rng = random.Random(SEED)
    kinds = ["preset", "edit", "render exr", "render npy"]
    cases = {("render exr", "OpenEXR import", int(signal_module.SIGTERM))}  # the one seen
    while len(cases) < n:
        kind = rng.choice(kinds)
        point = rng.choice([p for p in _SIGNAL_POINTS if p != "OpenEXR import"])
        cases.add((kind, point, int(rng.choice([signal_module.SIGTERM, signal_module.SIGINT]))))
    return sorted(cases)


@pytest.mark.parametrize(("kind", "point", "signum"), _signal_cases(14))
def test_signal_during_a_writer(
    warm: None,
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    kind: str,
    point: str,
    signum: int,
) -> None:
    import signal as signal_module

    source = tmp_path / "in.binary"
    source.write_bytes(VALID)
    argv, outputs = _writer_argv(kind, tmp_path, source)
    _signal_at(point, signum, monkeypatch)
    status, _, err = _run_quietly(argv)
    monkeypatch.undo()
    in_place = _SIGNAL_POINTS[point]
    word = "terminated" if signum == signal_module.SIGTERM else "interrupted"
    if in_place:
        # The whole output exists: the command succeeded.
        assert (status, err) == (0, ""), (argv, point, status, err)
        assert all(p.is_file() and p.stat().st_size > 0 for p in outputs)
    else:
        assert status == {signal_module.SIGTERM: 143, signal_module.SIGINT: 130}[signum]
        assert err.splitlines() == [f"brdfedit: {word}"], (argv, point, err)
        assert not any(p.exists() for p in outputs), (argv, point)
    assert _temps(tmp_path) == []


# --------------------------------------------- extreme floats for every numeric option

_EXTREMES = ["1e308", "-1e308", "1.7976931348623157e308", "5e-324", "-5e-324", "1e-300",
             "nan", "inf", "-inf", "179.9999", "4294967296", "-1", "0", "1e-7"]  # fmt: skip


def status_would_run(option: str, value: str) -> bool:
    """Whether ``value`` is a valid value of a report option (the report would run)."""
    try:
        number = int(value)
    except ValueError:
        return False
    if option.endswith("--folds"):
        return 2 <= number <= 100
    if option.endswith("--seed"):
        return 0 <= number < 2**32
    return 2 <= number <= 512  # analysis --resolution


def _numeric_cases(n: int) -> list[tuple[str, str]]:
    import random

    options = [
        "render --fov", "render --azimuth", "render --elevation", "render --exposure",
        "render --env-rotation", "render --spp", "render --size", "render --light",
        "render --light-intensity", "edit --chroma", "edit --ab", "edit --set",
        "sweep --to", "sweep --steps", "similar --top", "functionals --folds",
        "functionals --seed", "analysis --resolution", "interpolate --steps",
    ]  # fmt: skip
    rng = random.Random(SEED)
    drawn = {(rng.choice(options), rng.choice(_EXTREMES)) for _ in range(4 * n)}
    # A valid value of a report option runs the whole report (minutes): not a hostile
    # case, so it is not drawn (rather than drawn and skipped).
    hostile = {
        (o, v)
        for o, v in drawn
        if not (o.startswith(("functionals", "analysis")) and status_would_run(o, v))
    }
    return sorted(hostile)[:n]


def _numeric_argv(option: str, value: str, folder: Path, source: str) -> list[str]:
    command, name = option.split()
    fast = ["--size", "4", "--spp", "1", "--env", "none", "--quiet"]
    if name == "--light-intensity":
        name, value = "--light", f"0,0,1:{value}"
    elif name == "--light":
        value = f"{value},{value},{value}"
    elif name == "--ab":
        value = f"{value},{value}"
    elif name == "--set":
        value = f"glossy={value}"
    if command == "render":
        base = ["render", source, "-o", str(folder / "o.png"), *fast]
        return [*base, f"{name}={value}"]
    if command == "edit":
        return ["edit", source, "-o", str(folder / "o.binary"), f"{name}={value}"]
    if command == "sweep":
        args = {"--to": "0.5", "--steps": "1"}
        args[name] = value
        return ["sweep", source, "--attr", "glossy", "--to=" + args["--to"],
                "--steps=" + args["--steps"], "-o", str(folder / "o.png"), *fast]  # fmt: skip
    if command == "interpolate":
        return ["interpolate", source, "gray-plastic", f"--steps={value}", "-o",
                str(folder / "o.png"), *fast]  # fmt: skip
    if command == "similar":
        return ["similar", source, f"--top={value}"]
    if command == "functionals":
        return ["functionals", "report", f"{name}={value}"]
    return ["analysis", f"{name}={value}"]


@pytest.mark.parametrize(("option", "value"), _numeric_cases(24))
def test_extreme_number_for_an_option(warm: None, tmp_path: Path, option: str, value: str) -> None:
    source = tmp_path / "in.binary"
    source.write_bytes(VALID)
    argv = _numeric_argv(option, value, tmp_path, str(source))
    before = _snapshot(tmp_path)
    status, _, err = _run_quietly(argv)
    assert status in (0, 2), (argv, status, err)
    assert len(err.strip().splitlines()) <= 1, (argv, err)
    assert "Traceback" not in err and "Warning" not in err, (argv, err)
    if status == 2:
        assert option.split()[1].split("-intensity")[0] in err or "error" in err, (argv, err)
        assert _snapshot(tmp_path) == before, argv
    assert _temps(tmp_path) == []


# ----------------------------------------------- tampered cache files of each kind


def _space_arrays() -> dict[str, np.ndarray]:
    space.load_space()
    from brdfedit import config

    path = config.cache_dir() / f"space-{space.space_cache_key()}.npz"
    with np.load(path) as data:
        return {name: np.array(data[name]) for name in data.files}


_CACHE_TAMPERS = ["wrong shape", "NaN", "wrong dtype", "truncated", "not the format"]


@pytest.mark.parametrize("tamper", _CACHE_TAMPERS)
@pytest.mark.parametrize("kind", ["space", "hull ranges", "fit"])
def test_tampered_cache_is_never_used(
    warm: None, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, kind: str, tamper: str
) -> None:
    import json

    from brdfedit import config, fit
    from brdfedit.functionals import ATTRIBUTES

    if kind == "space":
        arrays = _space_arrays()
        name = {"wrong shape": "align_matrix", "NaN": "basis", "wrong dtype": "weights",
                "truncated": "mean", "not the format": "meta"}[tamper]  # fmt: skip
        value = arrays[name]
        arrays[name] = {
            "wrong shape": lambda: np.eye(4),
            "NaN": lambda: np.where(np.arange(value.size).reshape(value.shape) == 7, np.nan, value),
            "wrong dtype": lambda: value.astype(np.int32),
            "truncated": lambda: value[:-3],
            "not the format": lambda: np.frombuffer(b"\x00garbage", np.uint8),
        }[tamper]()
        path = tmp_path / "space.npz"
        np.savez(path, **arrays)
        assert space._load_cached_file(path) is None
        return
    if kind == "hull ranges":
        n, dim = len(ATTRIBUTES), 5
        good = {"attributes": list(ATTRIBUTES), "lo": [0.0] * n, "hi": [1.0] * n,
                "argmin": [[0.0] * dim] * n, "argmax": [[0.0] * dim] * n}  # fmt: skip
        path = tmp_path / "ranges.json"
        path.write_text(json.dumps(good))
        assert hull._read_ranges(path, tuple(ATTRIBUTES), dim) is not None  # the control
        bad = dict(good)
        if tamper == "wrong shape":
            bad["argmin"] = [[0.0] * 4] * n
        elif tamper == "NaN":
            bad["lo"] = [float("nan")] * n
        elif tamper == "wrong dtype":
            bad["hi"] = ["high"] * n
        elif tamper == "truncated":
            bad["lo"] = bad["lo"][:-1]
        text = json.dumps(bad) if tamper != "not the format" else "[1, 2"
        path.write_text(text)
        assert hull._read_ranges(path, tuple(ATTRIBUTES), dim) is None
        return
    # A fit cache entry: refused (None), or read back as a valid, finite fit.
    config.set_cache_dir(tmp_path / "cache")
    monkeypatch.setattr(config, "_cache_override", tmp_path / "cache")
    key = "0" * 24
    entry = fit._cache_path(key)
    assert entry is not None
    good = {"model": "ggx", "diffuse": [0.1, 0.1, 0.1], "specular": [0.5, 0.5, 0.5],
            "roughness": 0.2, "f0": 0.04, "error": 0.1, "relative_error": 0.01}  # fmt: skip
    bad: dict[str, Any] = dict(good)
    if tamper == "wrong shape":
        bad["diffuse"] = [0.1, 0.1]
    elif tamper == "NaN":
        bad["roughness"] = float("nan")
    elif tamper == "wrong dtype":
        bad["specular"] = "shiny"
    elif tamper == "truncated":
        del bad["f0"]
    entry.write_text(json.dumps(bad) if tamper != "not the format" else "\x00\x01")
    loaded = fit.load_cached_fit(key)
    if loaded is not None:
        d = loaded.to_dict()
        assert np.all(np.isfinite(np.asarray(d["diffuse"], float)))
        assert np.asarray(d["diffuse"]).shape == (3,) and np.isfinite(d["roughness"])
    config.set_cache_dir(None)


# ------------------------------------------------- empty strings for every option


def _value_options() -> list[tuple[tuple[str, ...], str]]:
    """(command path, option) for every option that takes a value, in every command."""
    import argparse

    found: list[tuple[tuple[str, ...], str]] = []

    def walk(parser: argparse.ArgumentParser, path: tuple[str, ...]) -> None:
        for action in parser._actions:
            if isinstance(action, argparse._SubParsersAction):
                for name, sub in action.choices.items():
                    walk(sub, (*path, name))
            elif action.option_strings and action.nargs != 0 and action.dest != "help":
                found.append((path, action.option_strings[-1]))

    walk(cli.build_parser(), ())
    return found


_REQUIRED = {"-o": "out.binary", "--output": "out.binary", "--attr": "glossy", "--to": "0.5"}


def test_empty_string_for_every_option(warm: None, tmp_path: Path) -> None:
    source = tmp_path / "in.binary"
    source.write_bytes(VALID)
    parser = cli.build_parser()
    cases = _value_options()
    assert len(cases) > 50  # every command's options, not a few
    for path, option in cases:
        sub = parser
        for name in path:
            sub = next(a for a in sub._actions if hasattr(a, "choices") and a.choices
                       and name in a.choices).choices[name]  # fmt: skip
        argv = list(path)
        for action in sub._actions:
            if not action.option_strings and action.dest not in ("help", "command", "action"):
                if action.nargs in (None, 1) or isinstance(action.nargs, int):
                    argv += [str(source)] * (action.nargs if isinstance(action.nargs, int) else 1)
            elif action.required and action.option_strings[-1] != option:
                value = _REQUIRED.get(action.option_strings[0], "1")
                value = str(next(iter(action.choices))) if action.choices else value
                argv += [action.option_strings[-1], value]
        argv += [f"{option}="]
        status, _, err = _run_quietly(argv)
        assert status == 2, (argv, status, err)
        lines = err.strip().splitlines()
        assert len(lines) == 1 and "Traceback" not in err, (argv, err)
        assert option in lines[0] or "empty" in lines[0], (argv, lines)
        assert _temps(tmp_path) == [] and not (tmp_path / "out.binary").exists()


# ------------------------------------------ outputs on a full and a read-only disk


@pytest.fixture()
def small_mounts(tmp_path: Path) -> Any:
    # Root-only: the test using it is marked skip_allowed.
    """A full and a read-only tmpfs (root and mount(8) only; else skipped)."""
    import shutil
    import subprocess

    if os.geteuid() != 0 or shutil.which("mount") is None:
        pytest.skip("mounting a small file system needs root")
    full, ro = tmp_path / "full", tmp_path / "ro"
    full.mkdir()
    ro.mkdir()
    made = []
    for folder, options in ((full, "size=256k"), (ro, "ro,size=64k")):
        proc = subprocess.run(["mount", "-t", "tmpfs", "-o", options, "tmpfs", str(folder)],
                              capture_output=True, check=False)  # fmt: skip
        if proc.returncode != 0:
            for done in made:
                subprocess.run(["umount", str(done)], check=False)
            pytest.skip(f"cannot mount a tmpfs here: {proc.stderr.decode().strip()}")
        made.append(folder)
    (full / "filler").write_bytes(b"\0" * (200 * 1024))  # a 35 MB table cannot fit
    yield full, ro
    for folder in made:
        subprocess.run(["umount", str(folder)], check=False)


@pytest.mark.skip_allowed(reason="root-only: mounting a small tmpfs needs root")
def test_outputs_on_full_and_read_only_file_systems(
    warm: None, tmp_path: Path, small_mounts: tuple[Path, Path]
) -> None:
    source = tmp_path / "in.binary"
    source.write_bytes(VALID)
    fast = ["--size", "4", "--spp", "1", "--env", "none", "--quiet"]
    for folder in small_mounts:
        before = sorted(p.name for p in folder.iterdir())
        for argv in (
            ["preset", "gray-plastic", "-o", str(folder / "p.binary"), "--quiet"],
            ["edit", str(source), "--chroma", "0.5", "-o", str(folder / "e.binary")],
            ["render", str(source), "-o", str(tmp_path / "r.png"), "--linear-out",
             str(folder / "r.npy"), "--size", "256", "--spp", "1", "--env", "none"],
            ["sweep", str(source), "--attr", "glossy", "--to", "0.5", "--steps", "1",
             "-o", str(tmp_path / "s.png"), "--save-dir", str(folder / "steps"), *fast],
        ):  # fmt: skip
            status, _, err = _run_quietly(argv)
            lines = err.strip().splitlines()
            assert status == 2 and len(lines) == 1, (argv, status, err)
            assert str(folder) in lines[0], (argv, lines)
            why = "No space left" if folder.name == "full" else "read-only file system"
            assert why in lines[0], (argv, lines)
            assert sorted(p.name for p in folder.iterdir()) == before, argv
            assert not (tmp_path / "r.png").exists() and not (tmp_path / "s.png").exists()
