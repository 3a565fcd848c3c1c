"""Truthful edits (issue 11, point 3 of its list and "What to build" 2; issue 19 part 3).

What ``edit --json`` reports as the after-state must be what ``info`` reads from the
saved file (to 1e-6: the report is the file's read-back); colour requests the table
cannot take are refused with a message naming the option, and nothing is written. The
independent check is ``brdfedit info`` on the written file (a fresh projection of the
bytes on disk).
"""

from __future__ import annotations

import contextlib
import io
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from brdfedit import cli, hull, space
from brdfedit.functionals import ATTRIBUTES

NAME = "gray-plastic"
TOL = 0.01  # what a colour edit may move an attribute (the solver's tolerance)
EXACT = 1e-6  # issue 19: a report equals the saved file's read-back


def run_main(*args: str) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        status = cli.main(list(args))
    return status, out.getvalue(), err.getvalue()


def info(path: Path) -> dict[str, Any]:
    status, out, err = run_main("info", str(path), "--json")
    assert status == 0, err
    data: dict[str, Any] = json.loads(out)
    return data


@pytest.fixture(scope="module")
def source(tmp_path_factory: pytest.TempPathFactory) -> Path:
    space.load_space()
    hull.load_normalisation()
    path = tmp_path_factory.mktemp("truthful") / f"{NAME}.binary"
    assert cli.main(["preset", NAME, "-o", str(path), "--quiet"]) == 0
    return path


def assert_report_matches_file(report: dict[str, Any], out: Path) -> dict[str, Any]:
    saved = info(out)
    for key, value in report["after"]["attributes"].items():
        assert abs(saved["attributes"][key] - value) <= EXACT, (key, saved["attributes"][key])
    np.testing.assert_allclose(saved["L"], report["after"]["L"], rtol=0, atol=EXACT)
    return saved


@pytest.mark.parametrize(
    ("args", "option"),
    [
        (("--ab", "1e6,1e6"), "--ab"),
        (("--ab", "100,100"), "--ab"),
        (("--chroma", "100"), "--chroma"),
        (("--chroma", "1e9"), "--chroma"),
        (("--ab", "1e308,0"), "--ab"),
    ],
)
def test_colour_requests_the_table_cannot_take_are_refused(
    source: Path, tmp_path: Path, args: tuple[str, ...], option: str
) -> None:
    out = tmp_path / "p.binary"
    status, stdout, stderr = run_main("edit", str(source), "-o", str(out), *args, "--json")
    assert status == 2
    assert stdout == ""
    lines = stderr.splitlines()
    assert len(lines) == 1, stderr  # no warnings, no traceback
    assert option in lines[0]
    assert not out.exists()
    assert list(tmp_path.iterdir()) == []


def test_an_attribute_edit_reports_the_others_as_the_file_reads_them(tmp_path: Path) -> None:
    # blue-acrylic's table, made glossier by 0.3, reads back with plastic-like 0.012
    # off the state's. It used to be refused ("would read plastic"); plastic-like was
    # not asked for, so the edit now goes through and reports the file's value (issue
    # 19: report the read-back), with glossy carried.
    out = tmp_path / "glossier.binary"
    status, stdout, stderr = run_main(
        "edit", "blue-acrylic", "-o", str(out), "--set", "glossy=+0.3", "--json"
    )
    assert status == 0, stderr
    report = json.loads(stdout)
    saved = assert_report_matches_file(report, out)
    goal = report["targets"]["glossy"]
    assert report["reached"]["glossy"] and abs(saved["attributes"]["glossy"] - goal) <= TOL


def test_refused_colour_requests_print_no_warnings(source: Path, tmp_path: Path) -> None:
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a RuntimeWarning (overflow) would fail here
        status, _, stderr = run_main(
            "edit", str(source), "-o", str(tmp_path / "p.binary"), "--chroma", "1e9"
        )
    assert status == 2, stderr


_REQUEST = st.tuples(
    st.one_of(st.none(), st.tuples(st.floats(-60, 60), st.floats(-60, 60))),
    st.one_of(st.none(), st.floats(0.0, 12.0)),
    st.one_of(st.none(), st.tuples(st.sampled_from(ATTRIBUTES), st.floats(0.05, 0.95))),
).filter(lambda r: any(v is not None for v in r))


@settings(
    max_examples=8,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
@given(request=_REQUEST)
def test_reported_after_state_is_the_saved_file(
    source: Path, tmp_path: Path, request: tuple[Any, Any, Any]
) -> None:
    ab, chroma, target = request
    out = tmp_path / "out.binary"
    args = ["edit", str(source), "-o", str(out), "--force", "--json"]
    if ab is not None:
        args += [f"--ab={ab[0]!r},{ab[1]!r}"]
    if chroma is not None:
        args += ["--chroma", repr(chroma)]
    if target is not None:
        args += ["--set", f"{target[0]}={target[1]!r}"]
    status, stdout, stderr = run_main(*args)
    event(f"exit {status}")
    if status == 2:
        # A refusal names the colour option it refuses and writes nothing.
        assert "--ab" in stderr or "--chroma" in stderr or "--set" in stderr, stderr
        assert not out.exists()
        return
    assert status == 0, stderr
    report = json.loads(stdout)
    saved = assert_report_matches_file(report, out)
    if target is None:
        # A colour edit keeps every attribute (as read from the file).
        for key, value in report["before"]["attributes"].items():
            assert abs(saved["attributes"][key] - value) <= TOL, key
    else:
        name, goal = target
        assert report["reached"][name] == (abs(saved["attributes"][name] - goal) <= TOL)
    out.unlink()
