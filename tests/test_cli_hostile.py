"""Hostile input, round three (issue 23): each item of its list, at its cause.

Every refusal is one line on stderr naming the option or file and what is wrong,
exit 2, before any work and without a partial output.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from cli_helpers import one_line, run_main

pytestmark = pytest.mark.usefixtures("reset_overrides")


# ------------------------------------------------------------ functionals report


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (("--seed", "-1"), "--seed -1"),
        (("--seed", "4294967296"), "--seed 4294967296"),
        (("--folds", "0"), "--folds 0"),
        (("--folds", "1"), "--folds 1"),
        (("--folds", "-3"), "--folds -3"),
    ],
)
def test_functionals_report_options_named(args: tuple[str, ...], needle: str) -> None:
    status, out, err = run_main("functionals", "report", *args)
    one_line(status, err, needle)
    assert out == ""


def test_functionals_report_too_many_folds_named() -> None:
    status, _, err = run_main("functionals", "report", "--folds", "100000")
    one_line(status, err, "--folds 100000", "folds must be in 2..")
