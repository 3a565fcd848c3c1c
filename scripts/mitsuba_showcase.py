"""Render a preset and an edit of it in Mitsuba 3 through the ``merl`` plugin.

Two spheres on a grey floor, lit by a rectangular area light and a dim sky, so the
picture shows what the editor's own viewer cannot: cast shadows and the floor's
reflection in the material. Left: the preset as it is; right: the edited material,
both MERL tables rendered by :mod:`brdfedit.mitsuba`.

Usage (from the repository root, with the package importable)::

    python scripts/mitsuba_showcase.py gold-metallic-paint --set glossy=+0.25 \
        -o docs/images/mitsuba-merl-plugin.jpg
"""

from __future__ import annotations

import argparse
import logging
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
from PIL import Image

from brdfedit import merl
from brdfedit.commands.edit import parse_set
from brdfedit.errors import BrdfEditError, InputError
from brdfedit.material import Material, open_source
from brdfedit.render.tonemap import to_display_uint8
from brdfedit.space import load_space

log = logging.getLogger("mitsuba_showcase")

# Scene layout (metres): spheres of radius 1 standing on the floor y = 0.
_SPHERE_X = 1.15
_FLOOR_HALF_SIZE = 8.0
_LIGHT_RADIANCE = 25.0
_SKY_RADIANCE = 0.3
_FLOOR_ALBEDO = 0.45
_JPEG_QUALITY = 90


def _scene(mi: Any, left: Path, right: Path, width: int, height: int, spp: int) -> Any:
    t = mi.ScalarTransform4f()
    sphere = {"type": "sphere", "radius": 1.0}
    return mi.load_dict(
        {
            "type": "scene",
            "integrator": {"type": "path", "max_depth": 4},
            "sensor": {
                "type": "perspective",
                "fov": 40.0,
                "to_world": t.look_at(
                    origin=[0.0, 3.0, 10.5], target=[0.0, 0.8, 0.0], up=[0, 1, 0]
                ),
                "film": {"type": "hdrfilm", "width": width, "height": height},
                "sampler": {"type": "independent", "sample_count": spp},
            },
            "left": {
                **sphere,
                "center": [-_SPHERE_X, 1.0, 0.0],
                "bsdf": {"type": "merl", "filename": str(left)},
            },
            "right": {
                **sphere,
                "center": [_SPHERE_X, 1.0, 0.0],
                "bsdf": {"type": "merl", "filename": str(right)},
            },
            "floor": {
                "type": "rectangle",
                "to_world": t.rotate([1, 0, 0], -90.0).scale(_FLOOR_HALF_SIZE),
                "bsdf": {"type": "diffuse", "reflectance": {"type": "rgb", "value": _FLOOR_ALBEDO}},
            },
            "light": {
                "type": "rectangle",
                "to_world": t.look_at(
                    origin=[-3.0, 5.5, 3.5], target=[0.0, 0.5, 0.0], up=[0, 1, 0]
                ).scale(0.9),
                "emitter": {"type": "area", "radiance": {"type": "rgb", "value": _LIGHT_RADIANCE}},
            },
            "sky": {"type": "constant", "radiance": {"type": "rgb", "value": _SKY_RADIANCE}},
        }
    )


def main(argv: list[str] | None = None) -> int:
    """Edit the preset, write both tables, render them with Mitsuba, save the image."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("preset", help="preset name or MERL .binary")
    parser.add_argument("--set", dest="sets", action="append", default=[], metavar="ATTR=VALUE")
    parser.add_argument("-o", "--output", required=True, help="image to write (.jpg or .png)")
    parser.add_argument("--size", default="480x270", help="WIDTHxHEIGHT (default 480x270)")
    parser.add_argument("--spp", type=int, default=32, help="samples per pixel (default 32)")
    parser.add_argument("--exposure", type=float, default=0.0, help="EV stops")
    parser.add_argument("--force", action="store_true", help="overwrite the output")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    try:
        import brdfedit.mitsuba as bm

        out = Path(args.output)
        if out.exists() and not args.force:
            raise InputError(f"{out}: file exists (use --force to overwrite)")
        width, height = (int(v) for v in args.size.lower().split("x"))
        table, name = open_source(args.preset)
        material = Material(source=table, name=name, space=load_space())
        targets: dict[str, float] = {}
        current = material.info()["attributes"]
        for text in args.sets:
            attr, value, relative = parse_set(text)
            if attr not in current:
                raise InputError(f"--set {text!r}: unknown attribute {attr!r}")
            targets[attr] = current[attr] + value if relative else value
        if targets:
            result = material.edit(targets)
            log.info("edit %s: %s", targets, result.message or "reached")
        after = material.info()["attributes"]
        for attr in targets:
            log.info("%s: %.3f -> %.3f", attr, current[attr], after[attr])
        with tempfile.TemporaryDirectory() as tmp:
            left, right = Path(tmp) / f"{name}.binary", Path(tmp) / f"{name}-edited.binary"
            merl.write(left, table)
            material.save(right, overwrite=True)
            scene = _scene(bm.mi, left, right, width, height, args.spp)
            start = time.perf_counter()
            image = np.array(bm.mi.render(scene, seed=1), dtype=np.float64)
            log.info(
                "rendered %dx%d at %d spp in %.0f s",
                width,
                height,
                args.spp,
                time.perf_counter() - start,
            )
        pixels = to_display_uint8(image, args.exposure)
        out.parent.mkdir(parents=True, exist_ok=True)
        kwargs: dict[str, Any] = (
            {"quality": _JPEG_QUALITY} if out.suffix.lower() in (".jpg", ".jpeg") else {}
        )
        Image.fromarray(pixels).save(out, **kwargs)
        print(f"wrote {out} ({out.stat().st_size // 1024} KB)")
    except BrdfEditError as exc:
        print(f"mitsuba_showcase: error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
