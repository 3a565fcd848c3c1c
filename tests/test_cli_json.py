"""Every ``--json`` report and JSON file is strict JSON (RFC 8259): no NaN, no Infinity.

Python's :mod:`json` reads ``NaN`` and ``Infinity`` back, so a plain ``json.loads`` would
miss them; :func:`strict_loads` refuses them the way JavaScript's ``JSON.parse`` does.
Values that were not computed (the error of an edited fit, never fitted; the relative
error of black data, a division by zero) are ``null``.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from brdfedit import cli, fit, merl, strictjson


def _reject(token: str) -> Any:
    raise ValueError(f"not JSON: {token}")


def strict_loads(text: str) -> Any:
    """``json.loads`` that fails on ``NaN``, ``Infinity`` and ``-Infinity``."""
    return json.loads(text, parse_constant=_reject)


def main_strict_json(capsys: pytest.CaptureFixture[str], *args: str) -> Any:
    capsys.readouterr()
    assert cli.main([*args, "--json"]) == 0
    return strict_loads(capsys.readouterr().out)


@pytest.fixture()
def black_file(tmp_path: Path) -> Path:
    path = tmp_path / "black.binary"
    merl.write(path, merl.MerlBRDF.from_rgb(np.zeros((3, *merl.SHAPE))))
    return path


def test_strict_loads_rejects_what_python_accepts() -> None:
    # The checker itself: the tokens Python writes by default are refused.
    text = json.dumps({"a": math.nan, "b": [math.inf, -math.inf]})
    assert math.isnan(json.loads(text)["a"])
    with pytest.raises(ValueError, match="not JSON"):
        strict_loads(text)


def test_dumps_writes_non_finite_numbers_as_null() -> None:
    data = {"x": np.float64("nan"), "y": (1.5, math.inf), "z": {"w": -math.inf, "n": 3}}
    assert strict_loads(strictjson.dumps(data)) == {
        "x": None,
        "y": [1.5, None],
        "z": {"w": None, "n": 3},
    }
    assert math.isnan(strictjson.number_or_nan(None))
    assert strictjson.number_or_nan(2) == 2.0


def test_edited_fit_json_has_null_errors(capsys: pytest.CaptureFixture[str]) -> None:
    # The reported case: the edited parameters were never fitted, so no error.
    data = main_strict_json(
        capsys, "fit", "blue-fabric", "--model", "ggx", "--set", "refstrng=+0.1"
    )
    params = data["edit"]["params"]
    assert params["error"] is None and params["relative_error"] is None
    assert data["relative_error"] is not None and 0 < data["relative_error"] < 1
    # The text report leaves the edited fit's (absent) error out.
    capsys.readouterr()
    assert cli.main(["fit", "blue-fabric", "--set", "refstrng=+0.1"]) == 0
    text = capsys.readouterr().out
    edited = text.split(", edited:")[1]
    assert "nan" not in text.lower() and "error" not in edited


@pytest.mark.usefixtures("reset_overrides")
def test_black_fit_json_report_and_cache_file_are_strict(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, black_file: Path
) -> None:
    cache = tmp_path / "cache"
    data = main_strict_json(capsys, "--cache", str(cache), "fit", str(black_file))
    # Black data: the relative error divides by 0, so it is not a number.
    assert data["relative_error"] is None and data["error"] >= 0
    files = list((cache / "fits").glob("fit-*.json"))
    assert len(files) == 1
    cached = strict_loads(files[0].read_text())
    assert cached["relative_error"] is None
    # The cached entry reads back (null as NaN) and the text report says why it is absent.
    assert math.isnan(fit.FitResult.from_dict(cached).relative_error)
    capsys.readouterr()
    assert cli.main(["--cache", str(cache), "fit", str(black_file)]) == 0
    text = capsys.readouterr().out
    assert "relative error undefined (the data are black)" in text
    assert "nan" not in text and "inf " not in text
