"""Draw the application icon (``assets/icon.png``): a glossy sphere on a rounded tile.

Run once from the repository root (``python packaging/make_icon.py``); the PNG is
committed, so builds do not need to run it. ``--ico``/``--icns`` also write the
Windows/macOS icon formats beside it for PyInstaller (Pillow writes both).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw

SIZE = 256
#: Base colour of the sphere (linear RGB), the light direction and the GGX-like gloss.
ALBEDO = np.array([0.05, 0.18, 0.55])
LIGHT = np.array([-0.45, 0.6, 0.66])
SHININESS = 60.0


def draw(size: int = SIZE) -> Image.Image:
    """The icon as an RGBA image of ``size`` × ``size`` pixels."""
    tile = Image.new("RGBA", (size, size), (0, 0, 0, 0))
    ImageDraw.Draw(tile).rounded_rectangle(
        (0, 0, size - 1, size - 1), radius=size // 6, fill=(38, 41, 48, 255)
    )
    y, x = np.mgrid[0:size, 0:size].astype(np.float64)
    u = (x + 0.5) / size * 2.0 - 1.0
    v = 1.0 - (y + 0.5) / size * 2.0
    r = 0.78
    d2 = (u / r) ** 2 + (v / r) ** 2
    inside = d2 < 1.0
    n = np.stack([u / r, v / r, np.sqrt(np.clip(1.0 - d2, 0.0, 1.0))], axis=-1)
    light = LIGHT / np.linalg.norm(LIGHT)
    half = light + np.array([0.0, 0.0, 1.0])
    half /= np.linalg.norm(half)
    diffuse = np.clip(n @ light, 0.0, None)[..., None] * ALBEDO
    spec = (np.clip(n @ half, 0.0, None) ** SHININESS)[..., None] * 0.9
    rgb = np.clip(diffuse + spec + 0.02, 0.0, 1.0) ** (1 / 2.2)
    sphere = np.zeros((size, size, 4), dtype=np.uint8)
    sphere[..., :3] = (rgb * 255).astype(np.uint8)
    # Soft edge: alpha falls off over about one pixel at the rim.
    edge = np.clip((1.0 - np.sqrt(d2)) * r * size / 2.0, 0.0, 1.0)
    sphere[..., 3] = np.where(inside, edge * 255, 0).astype(np.uint8)
    return Image.alpha_composite(tile, Image.fromarray(sphere, "RGBA"))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("assets/icon.png"))
    parser.add_argument("--ico", action="store_true", help="also write icon.ico (Windows)")
    parser.add_argument("--icns", action="store_true", help="also write icon.icns (macOS)")
    args = parser.parse_args()
    image = draw()
    image.save(args.out)
    if args.ico:
        image.save(args.out.with_suffix(".ico"), sizes=[(s, s) for s in (16, 32, 48, 256)])
    if args.icns:
        image.save(args.out.with_suffix(".icns"))


if __name__ == "__main__":
    main()
