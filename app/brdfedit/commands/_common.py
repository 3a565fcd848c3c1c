"""Helpers shared by the subcommands: progress bars and JSON output."""

from __future__ import annotations

import json
import re
import sys
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

from tqdm import tqdm

__all__ = ["NUMBER", "parse_number", "print_json", "stage_progress"]

#: A plain decimal number (no underscores, hex or words): what options accept.
NUMBER = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?"
_NUMBER_RE = re.compile(NUMBER)
_SPECIAL = ("nan", "+nan", "-nan", "inf", "+inf", "-inf", "infinity", "+infinity", "-infinity")


def parse_number(text: str) -> float:
    """``text`` as a float, accepting only plain decimal notation (and nan/inf, which the
    callers reject with their own message).

    ``float()`` alone reads ``0_5`` as 5.0 (digit grouping); here it is an error.

    Raises
    ------
    ValueError
        If ``text`` is not such a number.
    """
    stripped = text.strip()
    if _NUMBER_RE.fullmatch(stripped) is None and stripped.lower() not in _SPECIAL:
        raise ValueError(f"not a number: {text!r}")
    return float(stripped)


def print_json(data: Any) -> None:
    """Print data as indented JSON on stdout."""
    json.dump(data, sys.stdout, indent=2, sort_keys=False)
    sys.stdout.write("\n")


@contextmanager
def stage_progress(enabled: bool = True) -> Iterator[Callable[[str, float], None]]:
    """A ``(stage, fraction)`` callback that draws one tqdm bar per stage on stderr."""
    bars: dict[str, tqdm] = {}
    show = enabled and sys.stderr.isatty()

    def update(stage: str, fraction: float) -> None:
        if not show:
            return
        bar = bars.get(stage)
        if bar is None:
            for other in bars.values():
                other.close()
            bar = bars[stage] = tqdm(total=1000, desc=stage, file=sys.stderr, leave=False)
        bar.n = round(1000 * min(max(fraction, 0.0), 1.0))
        bar.refresh()

    try:
        yield update
    finally:
        for bar in bars.values():
            bar.close()
