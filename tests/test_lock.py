"""The environment the tests run in is the lock: ``requirements-lock.txt`` read
independently of the installer (names, ``==`` pins and environment markers, evaluated
by ``packaging``) against what ``importlib.metadata`` finds installed.

These hold in the README's ``.venv``, which ``scripts/bootstrap.sh`` makes from the lock;
in another environment they fail, naming the differences.
"""

from __future__ import annotations

import re
from importlib import metadata
from pathlib import Path

import pytest
from packaging.markers import Marker
from packaging.utils import canonicalize_name

ROOT = Path(__file__).resolve().parents[1]
LOCK = ROOT / "requirements-lock.txt"
#: Installed but not locked: the installer the venv is made with, and the project itself.
NOT_LOCKED = {"pip", "brdfedit"}
PIN = re.compile(r"^([A-Za-z0-9][A-Za-z0-9._-]*)==([^\s;\\]+)\s*(?:;\s*([^\\]+?))?\s*\\?$")


def _locked_here() -> dict[str, str]:
    """Name → version of every lock entry whose marker holds on this interpreter."""
    pins: dict[str, str] = {}
    for line in LOCK.read_text(encoding="utf-8").splitlines():
        if not line or line[0] in " #-":
            continue  # hashes, comments and options continue an entry
        match = PIN.match(line)
        if match is None:
            pytest.fail(f"{LOCK.name}: not a pinned requirement: {line!r}")
        name, version, marker = match.groups()
        if marker is None or Marker(marker).evaluate():
            key = canonicalize_name(name)
            if key in pins:
                pytest.fail(f"{LOCK.name}: {name} is pinned twice for this interpreter")
            pins[key] = version
    return pins


def _installed() -> dict[str, str]:
    return {
        canonicalize_name(dist.metadata["Name"]): dist.version for dist in metadata.distributions()
    }


def test_every_locked_package_is_installed_at_its_pinned_version() -> None:
    installed = _installed()
    wrong = {
        name: (version, installed.get(name))
        for name, version in _locked_here().items()
        if installed.get(name) != version
    }
    assert not wrong, f"locked version vs installed (None: missing): {wrong}"


def test_nothing_outside_the_lock_is_installed() -> None:
    extra = set(_installed()) - set(_locked_here()) - NOT_LOCKED
    assert not extra, f"installed but not in {LOCK.name}: {sorted(extra)}"


def test_every_lock_entry_carries_a_hash() -> None:
    text = LOCK.read_text(encoding="utf-8")
    entries = re.split(r"\n(?=[A-Za-z0-9])", text.strip())
    unhashed = [e.split()[0] for e in entries if "--hash=sha256:" not in e]
    assert not unhashed, f"entries without a hash: {unhashed}"


def test_the_lock_covers_the_dependencies_pyproject_declares() -> None:
    import tomllib

    project = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["project"]
    declared = list(project["dependencies"])
    for extra in ("test", "export", "plots", "cluster", "app"):
        declared += project["optional-dependencies"][extra]
    names = {canonicalize_name(re.split(r"[<>=\[; ]", d, maxsplit=1)[0]) for d in declared}
    missing = names - set(_locked_here())
    assert not missing, f"declared in pyproject.toml but not locked: {sorted(missing)}"
