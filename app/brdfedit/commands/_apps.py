"""Shared by the application commands (compare, similar, sweep, interpolate).

Opening materials (files or presets) in one space; for ``sweep`` and ``interpolate``,
rendering frames headless and laying out a labelled strip.

The frames use the project's renderer (:class:`brdfedit.render.Renderer`) with the same
scene options and defaults as ``brdfedit render`` (perspective camera at azimuth 25°,
elevation 20°); one GL context renders every frame of a command. Labels are drawn with
Pillow's built-in font.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from ..errors import InputError
from .render import _accumulate, _check_output, _png_writer, parse_size

__all__ = [
    "IMAGE_SUFFIXES",
    "MAX_JPEG_SIDE",
    "MAX_STRIP_PIXELS",
    "add_render_options",
    "check_image_output",
    "check_strip_args",
    "check_strip_size",
    "compose_strip",
    "render_frames",
    "scene_from_args",
    "strip_shape",
    "strip_writer",
]

#: Strip formats (PNG or JPEG keep the closing note's pictures small).
IMAGE_SUFFIXES = {".png", ".jpg", ".jpeg"}
#: Default frame size and samples per pixel of a strip.
DEFAULT_SIZE = "128"
DEFAULT_SPP = 32
#: Camera of ``brdfedit render``'s perspective default.
_AZIMUTH, _ELEVATION = 25.0, 20.0
_LABEL_HEIGHT = 30
_TITLE_WIDTH = 150
_BACKGROUND = (255, 255, 255)
_TEXT = (20, 20, 20)
_WARN = (190, 30, 30)
#: Largest strip, pixels: about 800 MB as RGB, and as much again in its frames. The
#: strip is checked against it before any work (64 steps of 8192 px frames asked for
#: 4.4 gigapixels and grew past 7.8 GB before it was stopped).
MAX_STRIP_PIXELS = 1 << 28
#: Longest side a JPEG file takes (libjpeg's JPEG_MAX_DIMENSION), pixels.
MAX_JPEG_SIDE = 65500


def add_render_options(parser: argparse.ArgumentParser) -> None:
    """``--mesh --env --size --spp --quiet``, as ``brdfedit render`` reads them."""
    parser.add_argument("--mesh", default="sphere", help="sphere, teapot, or a mesh file")
    parser.add_argument(
        "--env", default="studio", help="studio, sky, furnace, none, or a .hdr/.exr image"
    )
    parser.add_argument(
        "--size", default=DEFAULT_SIZE, metavar="N|WxH", help=f"frame size (default {DEFAULT_SIZE})"
    )
    parser.add_argument(
        "--spp",
        type=int,
        default=DEFAULT_SPP,
        metavar="N",
        help=f"samples per pixel (default {DEFAULT_SPP})",
    )
    parser.add_argument("--quiet", action="store_true", help="no progress bar")


def check_image_output(text: str, force: bool, inputs: Sequence[str] = ()) -> Path:
    """The strip's path: a PNG/JPEG in an existing folder, not existing unless ``force``."""
    return _check_output(text, "-o", IMAGE_SUFFIXES, force, list(inputs))


def check_strip_args(
    args: argparse.Namespace, inputs: Sequence[str], min_steps: int = 1, why: str = ""
) -> Path:
    """The checks both strip commands make first: ``-o`` (see :func:`check_image_output`)
    and ``--steps`` within ``min_steps``..``MAX_STEPS`` (``why``: the reason for a
    ``min_steps`` above 1, for the message); returns the strip's path."""
    from ..sweep import MAX_STEPS

    out = check_image_output(args.output, args.force, inputs)
    if not min_steps <= args.steps <= MAX_STEPS:
        reason = f" ({why})" if why else ""
        raise InputError(f"--steps {args.steps}: must be within {min_steps}..{MAX_STEPS}{reason}")
    return out


def strip_shape(
    size: tuple[int, int], columns: int, rows: int = 1, titles: bool = True
) -> tuple[int, int]:
    """(width, height) in pixels of the strip :func:`compose_strip` makes of ``rows``
    rows of ``columns`` frames of ``size`` (width, height), with or without titles."""
    w, h = size
    return (_TITLE_WIDTH if titles else 0) + columns * w, rows * (h + _LABEL_HEIGHT)


def check_strip_size(
    out: Path, size: tuple[int, int], columns: int, rows: int = 1, titles: bool = True
) -> None:
    """Refuse, before the work, a strip too large to hold or to write to ``out``.

    Raises
    ------
    InputError
        The strip (:func:`strip_shape`) has more than :data:`MAX_STRIP_PIXELS` pixels,
        or a side beyond :data:`MAX_JPEG_SIDE` for a JPEG ``out``.
    """
    width, height = strip_shape(size, columns, rows, titles)
    frames = f"{rows * columns} frames of {size[0]}x{size[1]}"
    what = f"-o {out}: a strip of {frames} is {width}x{height}"
    hint = "fewer --steps or a smaller --size"
    if width * height > MAX_STRIP_PIXELS:
        raise InputError(f"{what} pixels, more than {MAX_STRIP_PIXELS:,} ({hint})")
    jpeg = out.suffix.lower() in (".jpg", ".jpeg")
    if jpeg and max(width, height) > MAX_JPEG_SIDE:
        raise InputError(
            f"{what} pixels; a JPEG side is at most {MAX_JPEG_SIDE} ({hint}, or a .png)"
        )


def scene_from_args(args: argparse.Namespace) -> dict[str, Any]:
    """Validated scene settings (mesh, environment, size, spp) from the options."""
    from ..render import environment_from_spec, mesh_from_spec

    size = parse_size(args.size)
    if not 1 <= args.spp <= 1 << 16:
        raise InputError(f"--spp must be within 1..{1 << 16}, got {args.spp}")
    return {
        "mesh": mesh_from_spec(args.mesh),
        "env": environment_from_spec(args.env),
        "size": size,
        "spp": int(args.spp),
        "quiet": bool(args.quiet),
    }


def render_frames(
    tables: Iterable[npt.NDArray[np.float32]], scene: dict[str, Any]
) -> list[npt.NDArray[np.uint8]]:
    """Render each table (float32 (3, 90, 90, 180) physical) to an sRGB uint8 (H, W, 3)."""
    from ..render import Camera
    from ..render.context import create_headless_context
    from ..render.renderer import Renderer

    frames: list[npt.NDArray[np.uint8]] = []
    ctx = create_headless_context()
    try:
        renderer = Renderer(ctx, scene["size"])
        try:
            renderer.set_mesh(scene["mesh"])
            renderer.set_environment(scene["env"])
            renderer.set_camera(Camera("perspective", azimuth=_AZIMUTH, elevation=_ELEVATION))
            for table in tables:
                renderer.set_material(table)
                _accumulate(renderer, scene["spp"], quiet=scene["quiet"])
                frames.append(np.ascontiguousarray(renderer.read_display()[..., :3]))
        finally:
            renderer.release()
    finally:
        ctx.release()
    return frames


def _font(size: int) -> Any:
    from PIL import ImageFont

    return ImageFont.load_default(size=size)


def compose_strip(
    rows: Sequence[Sequence[npt.NDArray[np.uint8]]],
    labels: Sequence[Sequence[str]],
    row_titles: Sequence[str] | None = None,
    warn: Sequence[Sequence[bool]] | None = None,
) -> npt.NDArray[np.uint8]:
    """Frames in rows, each with a label underneath (red where ``warn``), as one image.

    Parameters
    ----------
    rows
        Rows of equally sized (H, W, 3) uint8 frames.
    labels
        One label per frame (two lines at most, separated by ``\\n``).
    row_titles
        Optional title per row, drawn in a column on the left.
    warn
        Frames whose label is drawn in red (e.g. a step the hull stopped).
    """
    from PIL import Image, ImageDraw

    h, w = rows[0][0].shape[:2]
    n_cols = max(len(r) for r in rows)
    left = _TITLE_WIDTH if row_titles else 0
    cell_h = h + _LABEL_HEIGHT
    canvas = Image.new("RGB", (left + n_cols * w, len(rows) * cell_h), _BACKGROUND)
    draw = ImageDraw.Draw(canvas)
    font = _font(11)
    for r, row in enumerate(rows):
        for c, frame in enumerate(row):
            canvas.paste(Image.fromarray(np.ascontiguousarray(frame)), (left + c * w, r * cell_h))
            colour = _WARN if warn is not None and warn[r][c] else _TEXT
            draw.multiline_text(
                (left + c * w + 3, r * cell_h + h + 2), labels[r][c], fill=colour, font=font
            )
        if row_titles:
            draw.multiline_text((4, r * cell_h + h // 2 - 12), row_titles[r], fill=_TEXT, font=font)
    return np.asarray(canvas)


def strip_writer(path: Path, image: npt.NDArray[np.uint8]) -> Callable[[Path], None]:
    """A :mod:`brdfedit.fileio` writer callback for a strip image (PNG or JPEG by suffix)."""
    if path.suffix.lower() == ".png":
        return _png_writer(path, image, keep_alpha=False)
    from PIL import Image

    data = np.ascontiguousarray(image[..., :3])

    def writer(tmp: Path) -> None:
        Image.fromarray(data).save(tmp, format="JPEG", quality=88)

    return writer
