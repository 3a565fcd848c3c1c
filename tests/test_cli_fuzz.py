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
