"""Render a material (MERL file or preset) on a sphere or teapot to an image, headless.

Contract (``--mesh sphere --camera ortho``): a unit sphere at the origin fills the
square frame [−1, 1]², viewed along −z with +x right and +y up. ``--light X,Y,Z`` is
the direction towards a directional light of irradiance 1 (× INTENSITY); ``--env none``
means no other light. ``--linear-out`` writes float32 H×W×3 linear radiance, first row
at the top, background 0. ``--no-background`` gives a PNG with alpha 0 outside the
object. Every argument and input file is checked before rendering; outputs are
written atomically, so an error never leaves a partial file.
"""

from __future__ import annotations

import argparse
import os
import re
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from .. import fileio
from ..errors import InputError
from ._common import NUMBER

__all__ = ["parse_light", "parse_size", "register", "run"]


_IMAGE_SUFFIXES = {".png": "PNG", ".tif": "TIFF", ".tiff": "TIFF", ".webp": "WEBP"}
_NUMBER = NUMBER


def parse_size(text: str) -> tuple[int, int]:
    """``N`` or ``WxH`` → (width, height), each within 1..8192."""
    from ..render.renderer import MAX_SIZE

    m = re.fullmatch(r"\s*(\d+)\s*(?:[xX×]\s*(\d+)\s*)?", text)
    if m is None:
        raise InputError(f"--size: expected N or WxH (e.g. 512 or 640x480), got {text!r}")
    w = int(m.group(1))
    h = int(m.group(2)) if m.group(2) is not None else w
    if not (1 <= w <= MAX_SIZE and 1 <= h <= MAX_SIZE):
        raise InputError(f"--size: each side must be within 1..{MAX_SIZE}, got {w}x{h}")
    return w, h


def parse_light(text: str) -> tuple[tuple[float, float, float], float]:
    """``X,Y,Z[:INTENSITY]`` → (direction towards the light, intensity ≥ 0)."""
    m = re.fullmatch(
        rf"\s*({_NUMBER})\s*,\s*({_NUMBER})\s*,\s*({_NUMBER})\s*(?::\s*({_NUMBER})\s*)?", text
    )
    if m is None:
        raise InputError(f"--light: expected X,Y,Z or X,Y,Z:INTENSITY, got {text!r}")
    direction = (float(m.group(1)), float(m.group(2)), float(m.group(3)))
    intensity = float(m.group(4)) if m.group(4) is not None else 1.0
    if not all(np.isfinite(direction)) or max(abs(c) for c in direction) == 0.0:
        raise InputError(f"--light: direction must be a finite non-zero vector, got {text!r}")
    from ..render.scene import DirectionalLight

    try:
        # The renderer's own rule on intensities (finite, >= 0, at most MAX_RENDER_VALUE).
        DirectionalLight(direction, intensity).rgb()
    except InputError as exc:
        raise InputError(f"--light: {exc} (in {text!r})") from None
    return direction, intensity


def register(subparsers: Any) -> None:
    """Add the ``render`` subcommand."""
    p = subparsers.add_parser(
        "render",
        help="render a material on a sphere or teapot to an image",
        description=__doc__.split("\n\n")[0] if __doc__ else None,
        epilog=(__doc__.split("\n\n", 1)[1] if __doc__ else None),
    )
    p.add_argument("input", metavar="IN", help="MERL .binary, neural-BRDF .h5 or preset name")
    p.add_argument("-o", "--output", required=True, metavar="OUT.png", help="picture (PNG)")
    p.add_argument(
        "--mesh", default="sphere", help="sphere, teapot, or a mesh file (OBJ, PLY, glTF, …)"
    )
    p.add_argument(
        "--env", default="studio", help="studio, sky, furnace, none, or a .hdr/.exr lat-long image"
    )
    p.add_argument(
        "--env-rotation",
        type=float,
        default=0.0,
        metavar="DEG",
        help="turn the environment about +y",
    )
    p.add_argument(
        "--light",
        action="append",
        default=[],
        metavar="X,Y,Z[:INTENSITY]",
        help="directional light towards X,Y,Z, irradiance 1 (× INTENSITY); repeatable",
    )
    p.add_argument("--camera", choices=("perspective", "ortho"), default="perspective")
    p.add_argument(
        "--azimuth", type=float, default=None, metavar="DEG", help="orbit angle about +y"
    )
    p.add_argument(
        "--elevation", type=float, default=None, metavar="DEG", help="orbit angle above the horizon"
    )
    p.add_argument(
        "--fov", type=float, default=30.0, metavar="DEG", help="perspective field of view"
    )
    p.add_argument(
        "--size", default="512", metavar="N|WxH", help="image size in pixels (default 512)"
    )
    p.add_argument(
        "--spp", type=int, default=64, metavar="N", help="samples per pixel (default 64)"
    )
    p.add_argument("--exposure", type=float, default=0.0, metavar="EV", help="exposure in stops")
    p.add_argument("--tonemap", choices=("linear", "filmic"), default="filmic")
    p.add_argument("--no-background", action="store_true", help="transparent background")
    p.add_argument("--linear-out", metavar="OUT.npy|OUT.exr", help="also write linear radiance")
    p.add_argument("--force", action="store_true", help="overwrite OUT (and --linear-out)")
    p.add_argument(
        "--quiet", action="store_true", help="no progress bar (drawn only on a terminal)"
    )
    p.set_defaults(func=run)


def _shortest(value: float) -> str:
    """``value`` in the fewest digits that give it back exactly (179.9999, not 180)."""
    text = repr(float(value))
    return text[:-2] if text.endswith(".0") else text


def _check_output(
    path_text: str, option: str, suffixes: set[str], force: bool, inputs: list[str]
) -> Path:
    path = Path(path_text)
    if path.suffix.lower() not in suffixes and not path_text.endswith(("/", os.sep)):
        raise InputError(f"{option} {path}: expected one of {', '.join(sorted(suffixes))}")
    target = fileio.check_target(path_text, force, inputs=inputs, option=option)
    # Rendering takes seconds: a folder that cannot be written is named before it.
    fileio.check_folder_writable(target, option, named=path_text)
    return target


def _load_input(text: str) -> Any:
    from .. import merl, nbrdf
    from ..material import check_material_path

    check_material_path(text)
    path = Path(text)
    looks_like_path = path.suffix != "" or os.sep in text or (os.altsep or "/") in text
    if os.path.exists(path) and nbrdf.is_neural_file(path):
        return nbrdf.decode(path)
    if os.path.exists(path) or looks_like_path:
        return merl.read(path)
    return nbrdf.preset(text)


def _check_table_range(brdf: Any, name: str) -> None:
    from ..render.texture import MAX_RENDER_VALUE

    peak = float(np.max(brdf.rgb))
    if peak > MAX_RENDER_VALUE:
        raise InputError(
            f"{name}: BRDF values up to {peak:.3g} sr^-1 are beyond what the renderer takes "
            f"({MAX_RENDER_VALUE:g})"
        )


def _png_writer(
    path: Path, image: npt.NDArray[np.uint8], keep_alpha: bool
) -> Callable[[Path], None]:
    from PIL import Image

    fmt = _IMAGE_SUFFIXES[path.suffix.lower()]
    data = np.ascontiguousarray(image if keep_alpha else image[..., :3])

    def writer(tmp: Path) -> None:
        Image.fromarray(data).save(tmp, format=fmt)

    return writer


def _linear_writer(path: Path, linear: npt.NDArray[np.float32]) -> Callable[[Path], None]:
    from ..render.environments import finite_float32, write_exr_to

    # Radiance beyond float32 (e.g. --light 0,0,1:1e308) is clamped: never Inf in a file.
    data = finite_float32(linear, "the rendered linear image")
    if path.suffix.lower() == ".npy":

        def writer(tmp: Path) -> None:
            with tmp.open("wb") as fh:
                np.save(fh, data)

        return writer
    return lambda tmp: write_exr_to(tmp, data)


def run(args: argparse.Namespace) -> int:
    """Validate everything, render, then write the outputs atomically."""
    from ..render import Camera, DirectionalLight, environment_from_spec, mesh_from_spec
    from ..render.camera import MAX_FOV, MIN_FOV
    from ..render.context import create_headless_context
    from ..render.renderer import MAX_LIGHTS, Renderer

    inputs = [args.input, args.mesh, args.env]
    out = _check_output(args.output, "-o", set(_IMAGE_SUFFIXES), args.force, inputs)
    linear_out = (
        _check_output(args.linear_out, "--linear-out", {".npy", ".exr"}, args.force, inputs)
        if args.linear_out
        else None
    )
    if linear_out is not None and os.path.abspath(linear_out) == os.path.abspath(out):
        raise InputError("--linear-out must differ from -o")
    size = parse_size(args.size)
    if not 1 <= args.spp <= 1 << 20:
        raise InputError(f"--spp must be within 1..{1 << 20}, got {args.spp}")
    if np.isfinite(args.fov) and not MIN_FOV <= args.fov < MAX_FOV:
        raise InputError(
            f"--fov {_shortest(args.fov)}: field of view must be in "
            f"[{MIN_FOV:g}, {MAX_FOV:g}) degrees"
        )
    for name, value in (
        ("--exposure", args.exposure),
        ("--env-rotation", args.env_rotation),
        ("--fov", args.fov),
        ("--azimuth", args.azimuth),
        ("--elevation", args.elevation),
    ):
        if value is not None and not np.isfinite(value):
            raise InputError(f"{name} must be finite, got {value}")
    if abs(args.exposure) > 64:
        raise InputError(f"--exposure must be within ±64 EV, got {args.exposure}")
    lights = [DirectionalLight(*parse_light(text)) for text in args.light]
    if len(lights) > MAX_LIGHTS:
        raise InputError(f"at most {MAX_LIGHTS} --light options, got {len(lights)}")
    ortho = args.camera == "ortho"
    camera = Camera(
        projection=args.camera,
        azimuth=args.azimuth if args.azimuth is not None else (0.0 if ortho else 25.0),
        elevation=args.elevation if args.elevation is not None else (0.0 if ortho else 20.0),
        fov=args.fov,
    )
    mesh = mesh_from_spec(args.mesh)
    env = environment_from_spec(args.env)
    brdf = _load_input(args.input)
    _check_table_range(brdf, args.input)

    ctx = create_headless_context()
    try:
        renderer = Renderer(ctx, size)
        renderer.set_material(brdf)
        renderer.set_mesh(mesh)
        renderer.set_environment(env)
        renderer.set_env_rotation(args.env_rotation)
        renderer.set_lights(lights)
        renderer.set_camera(camera)
        renderer.set_exposure(args.exposure)
        renderer.set_tonemap(args.tonemap)
        renderer.set_background(not args.no_background)
        _accumulate(renderer, args.spp, quiet=args.quiet)
        display = renderer.read_display()
        linear = renderer.read_linear() if linear_out is not None else None
        renderer.release()
    finally:
        ctx.release()
    items = [(out, _png_writer(out, display, keep_alpha=args.no_background))]
    if linear_out is not None and linear is not None:
        items.append((linear_out, _linear_writer(linear_out, linear)))
    fileio.write_files(items, overwrite=args.force, inputs=inputs)
    return 0


def _accumulate(renderer: Any, spp: int, quiet: bool) -> None:
    from tqdm import tqdm

    show = not quiet and sys.stderr.isatty()
    with tqdm(total=spp, unit="spp", file=sys.stderr, disable=not show, leave=False) as bar:
        done = 0
        # Chunks keep the bar moving without a GPU sync after every pass.
        chunk = max(1, min(16, spp // 32 or 1))
        while done < spp:
            step = min(chunk, spp - done)
            renderer.render_samples(step)
            renderer.ctx.finish()
            done += step
            bar.update(step)
