"""Checking a datasets folder against the manifest shipped with the package.

The package does not contain the data, only the list of the files it expects (name,
size, SHA-256) in the asset ``datasets-manifest.json``, and where each part comes from:

- ``merl_nbrdf/``: the neural-BRDF encodings of the 100 MERL materials, from
  asztr/Neural-BRDF, ``data/merl_nbrdf.zip`` (MIT licence), unzipped;
- ``serrano2016/``: the study data of Serrano et al. 2016, from
  ana-serrano/Material-app, ``surveydata_and_training/``.

:func:`check_folder` compares a folder with that list; :func:`write_manifest` makes the
list from a folder known to be good (``scripts/make_datasets_manifest.py``).
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from . import fileio
from .resources import read_asset_text

__all__ = [
    "MANIFEST_ASSET",
    "CheckResult",
    "check_folder",
    "load_manifest",
    "make_manifest",
    "write_manifest",
]

MANIFEST_ASSET = "datasets-manifest.json"
#: Where each top-level part of the datasets folder comes from.
SOURCES: dict[str, str] = {
    "merl_nbrdf": "asztr/Neural-BRDF, data/merl_nbrdf.zip (MIT), unzipped",
    "serrano2016": "ana-serrano/Material-app, surveydata_and_training/",
}
_HASH_BLOCK = 1 << 20
#: Names listed in full in a one-line report before the rest are counted.
_SHOWN = 3


@dataclass
class CheckResult:
    """What :func:`check_folder` found.

    Attributes
    ----------
    folder
        The folder checked.
    checked
        Number of files the manifest lists.
    missing, wrong_size, wrong_hash
        Relative paths (POSIX) of the files missing, of the wrong size, or whose
        SHA-256 differs.
    """

    folder: Path
    checked: int
    missing: list[str] = field(default_factory=list)
    wrong_size: list[str] = field(default_factory=list)
    wrong_hash: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        """Whether every listed file is present and intact."""
        return not (self.missing or self.wrong_size or self.wrong_hash)

    def parts_affected(self) -> list[str]:
        """The top-level parts (``merl_nbrdf``, ``serrano2016``) with a problem."""
        names = self.missing + self.wrong_size + self.wrong_hash
        return sorted({name.split("/", 1)[0] for name in names})

    def summary(self) -> str:
        """One line: all good, or what is missing or damaged and where it comes from."""
        if self.ok:
            return f"{self.folder}: all {self.checked} dataset files present and intact"
        problems = []
        for label, names in (
            ("missing", self.missing),
            ("wrong size", self.wrong_size),
            ("wrong checksum", self.wrong_hash),
        ):
            if names:
                shown = ", ".join(names[:_SHOWN])
                more = f" and {len(names) - _SHOWN} more" if len(names) > _SHOWN else ""
                problems.append(f"{len(names)} {label} ({shown}{more})")
        origin = "; ".join(
            f"{part}/ comes from {SOURCES.get(part, 'an unknown source')}"
            for part in self.parts_affected()
        )
        return f"{self.folder}: {', '.join(problems)} of {self.checked} files; {origin}"


def _sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as fh:
        while block := fh.read(_HASH_BLOCK):
            digest.update(block)
    return digest.hexdigest()


def make_manifest(folder: Path) -> dict[str, Any]:
    """The manifest of the data files under ``folder`` (its parts in :data:`SOURCES`)."""
    files = []
    for part in sorted(SOURCES):
        for path in sorted((folder / part).rglob("*")):
            if path.is_file():
                rel = path.relative_to(folder).as_posix()
                files.append([rel, path.stat().st_size, _sha256(path)])
    return {"sources": SOURCES, "files": files}


def write_manifest(folder: Path, out: Path) -> int:
    """Write the manifest of ``folder`` to ``out`` atomically; returns the file count."""
    manifest = make_manifest(folder)
    lines = ",\n".join("    " + json.dumps(entry) for entry in manifest["files"])
    text = f'{{\n  "sources": {json.dumps(manifest["sources"])},\n  "files": [\n{lines}\n  ]\n}}\n'
    fileio.write_text(out, text)
    return len(manifest["files"])


def load_manifest() -> list[tuple[str, int, str]]:
    """The shipped list of (relative path, size in bytes, SHA-256 hex)."""
    data = json.loads(read_asset_text(MANIFEST_ASSET))
    return [(str(name), int(size), str(digest)) for name, size, digest in data["files"]]


def check_folder(folder: Path, checksums: bool = True) -> CheckResult:
    """Compare ``folder`` with the shipped manifest.

    Parameters
    ----------
    folder
        A datasets folder (holding ``merl_nbrdf/`` and ``serrano2016/``).
    checksums
        Also compare SHA-256 digests (else only presence and sizes).
    """
    manifest = load_manifest()
    result = CheckResult(folder=folder, checked=len(manifest))
    for name, size, digest in manifest:
        path = folder / name
        if not path.is_file():
            result.missing.append(name)
        elif path.stat().st_size != size:
            result.wrong_size.append(name)
        elif checksums and _sha256(path) != digest:
            result.wrong_hash.append(name)
    return result
