"""Write ``assets/datasets-manifest.json`` from a datasets folder known to be good.

Usage (from the repository root)::

    .venv/bin/python scripts/make_datasets_manifest.py [../shared/datasets]

Only names, sizes and SHA-256 digests go into the manifest, never the data.
"""

from __future__ import annotations

import sys
from pathlib import Path

from brdfedit.datasets import MANIFEST_ASSET, write_manifest

if __name__ == "__main__":
    folder = Path(sys.argv[1] if len(sys.argv) > 1 else "../shared/datasets")
    count = write_manifest(folder, Path("assets") / MANIFEST_ASSET)
    print(f"{count} files listed in assets/{MANIFEST_ASSET}")
