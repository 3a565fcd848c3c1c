"""Strict JSON (RFC 8259) text for every report and JSON file brdfedit writes.

Python's :mod:`json` writes a non-finite float as ``NaN`` / ``Infinity`` by default,
which is not JSON: most parsers (JavaScript's ``JSON.parse``, jq, serde) reject the
whole document. brdfedit uses NaN for "not computed" (for example the error of an
edited fit, which was never fitted), so such values are written as ``null`` here and the
encoder runs with ``allow_nan=False``, so that a non-finite number can never slip
through another way.

Text is made valid Unicode too: a file name that is not UTF-8 reaches Python as lone
surrogates (``os.fsdecode``'s surrogateescape), which :mod:`json` writes as ``"\udcff"``,
an escape strict UTF-8 parsers reject. Such bytes are written as the text ``\xff``
(a backslash, ``x`` and two hex digits), so the name stays readable and its bytes can be
told; any other lone surrogate becomes U+FFFD.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from typing import Any

__all__ = ["dumps", "number_or_nan", "to_strict"]


def number_or_nan(value: Any) -> float:
    """``value`` as a float, NaN where it is None: how a reader takes back a number that
    :func:`dumps` wrote as ``null`` ("not computed")."""
    return math.nan if value is None else float(value)


def to_strict(data: Any) -> Any:
    """``data`` with every non-finite float (NaN, ±inf) replaced by None, recursively.

    Mappings and lists/tuples are copied (tuples become lists, as :mod:`json` writes
    them); other values are returned unchanged. A float subclass such as
    ``numpy.float64`` counts as a float.
    """
    if isinstance(data, float):
        return data if math.isfinite(data) else None
    if isinstance(data, str):
        return _valid_text(data)
    if isinstance(data, Mapping):
        return {
            _valid_text(key) if isinstance(key, str) else key: to_strict(value)
            for key, value in data.items()
        }
    if isinstance(data, list | tuple):
        return [to_strict(value) for value in data]
    return data


def _valid_text(text: str) -> str:
    """``text`` without lone surrogates (see the module docstring)."""
    try:
        text.encode("utf-8")
        return text
    except UnicodeEncodeError:
        pass
    out = []
    for char in text:
        code = ord(char)
        if 0xDC80 <= code <= 0xDCFF:  # a byte that surrogateescape kept
            out.append(f"\\x{code - 0xDC00:02x}")
        elif 0xD800 <= code <= 0xDFFF:
            out.append("\ufffd")
        else:
            out.append(char)
    return "".join(out)


def dumps(data: Any, *, indent: int | None = None, compact: bool = False) -> str:
    """``data`` as strict JSON text: non-finite floats become ``null``.

    Parameters
    ----------
    data
        Plain data (dicts, lists, str, int, float, bool, None).
    indent
        Indentation (spaces) of a pretty-printed document; None for one line.
    compact
        Leave out the spaces after ``,`` and ``:`` (for embedded JSON, e.g. a GLB chunk).

    Raises
    ------
    TypeError
        For a value :mod:`json` cannot encode (a non-finite float is replaced first, so
        ``allow_nan=False`` never fires on one).
    """
    separators = (",", ":") if compact else None
    return json.dumps(to_strict(data), indent=indent, separators=separators, allow_nan=False)
