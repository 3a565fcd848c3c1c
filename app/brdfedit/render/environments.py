"""Environments for image-based lighting: procedural ones and lat-long image files.

Convention (y up, like the meshes): a lat-long image of W×H texels maps texel
coordinate u ∈ [0, 1) (left to right) and v ∈ [0, 1] (top to bottom) to the direction

    θ = v·π,  φ = 2π(u − ½),  d = (sin θ sin φ, cos θ, −sin θ cos φ),

so the top row is the zenith (+y), the image centre looks along −z (behind an object
seen by the default camera at +z) and u = ¾ is +x. The image holds the radiance
arriving *from* each direction, linear, in the renderer's units (a uniform
environment of 1 makes a white Lambertian surface reflect 1).

Importance sampling (:func:`importance_tables`) uses the luminance times sin θ per
texel: a marginal CDF over rows and a conditional CDF per row, and the density
``pdf_uv`` of (u, v) over [0, 1]², so that the solid-angle density of a direction is
``pdf_uv / (2π² sin θ)``.

Files: Radiance ``.hdr`` (RGBE, flat or run-length encoded; read and written here),
OpenEXR ``.exr`` (through the OpenEXR package), and 8-bit images through Pillow
(decoded from sRGB to linear).
"""

from __future__ import annotations

import functools
import os
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt

from .. import fileio
from ..colours import LUMINANCE
from ..errors import InputError

__all__ = [
    "ENVIRONMENT_NAMES",
    "Environment",
    "SamplingTables",
    "direction_to_uv",
    "environment_from_spec",
    "finite_float32",
    "furnace",
    "importance_tables",
    "load_environment",
    "none",
    "read_exr",
    "read_hdr",
    "sky",
    "studio",
    "uv_to_direction",
    "write_exr",
    "write_exr_to",
    "write_hdr",
]

#: Names accepted by :func:`environment_from_spec` besides a file path.
ENVIRONMENT_NAMES: tuple[str, ...] = ("studio", "sky", "furnace", "none")

_MAX_WIDTH = 4096


@dataclass(frozen=True, eq=False)
class Environment:
    """A lat-long environment.

    Attributes
    ----------
    radiance
        Linear RGB radiance, shape (H, W, 3), float32, finite and ≥ 0.
    name
        What it is ("studio", a file name, …).
    """

    radiance: npt.NDArray[np.float32]
    name: str = "environment"

    @property
    def is_black(self) -> bool:
        """True when the environment emits nothing (no image-based lighting)."""
        return not bool(np.any(self.radiance > 0))

    @property
    def size(self) -> tuple[int, int]:
        """(width, height) in texels."""
        return int(self.radiance.shape[1]), int(self.radiance.shape[0])


def uv_to_direction(u: npt.ArrayLike, v: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """Unit directions (..., 3) of lat-long coordinates (see the module docstring)."""
    theta = np.asarray(v, dtype=np.float64) * np.pi
    phi = 2.0 * np.pi * (np.asarray(u, dtype=np.float64) - 0.5)
    st = np.sin(theta)
    return np.stack([st * np.sin(phi), np.cos(theta), -st * np.cos(phi)], axis=-1)


def direction_to_uv(d: npt.ArrayLike) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """Lat-long coordinates (u ∈ [0, 1), v ∈ [0, 1]) of directions (..., 3)."""
    a = np.asarray(d, dtype=np.float64)
    a = a / np.linalg.norm(a, axis=-1, keepdims=True)
    v = np.arccos(np.clip(a[..., 1], -1.0, 1.0)) / np.pi
    u = np.mod(np.arctan2(a[..., 0], -a[..., 2]) / (2.0 * np.pi) + 0.5, 1.0)
    return u, v


def _texel_directions(width: int, height: int) -> npt.NDArray[np.float64]:
    u = (np.arange(width) + 0.5) / width
    v = (np.arange(height) + 0.5) / height
    uu, vv = np.meshgrid(u, v)
    return uv_to_direction(uu, vv)


def _unit(v: npt.ArrayLike) -> npt.NDArray[np.float64]:
    a = np.asarray(v, dtype=np.float64)
    return a / np.linalg.norm(a)


def _smooth_box(x: npt.NDArray[np.float64], half: float, soft: float) -> npt.NDArray[np.float64]:
    t = np.clip((half - np.abs(x)) / soft + 0.5, 0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)


def _panel(
    d: npt.NDArray[np.float64],
    towards: tuple[float, float, float],
    half_size: tuple[float, float],
    soft: float = 0.06,
) -> npt.NDArray[np.float64]:
    """Coverage in [0, 1] of a soft rectangular panel seen in direction ``towards``.

    The panel is a rectangle on the plane tangent to the unit sphere at ``towards``
    (half sizes in that plane), its long side as level as possible.
    """
    c = _unit(towards)
    helper = np.array([0.0, 1.0, 0.0]) if abs(c[1]) < 0.95 else np.array([0.0, 0.0, 1.0])
    right = _unit(np.cross(helper, c))
    up = np.cross(c, right)
    depth = d @ c
    with np.errstate(divide="ignore", invalid="ignore"):
        x = np.where(depth > 1e-3, (d @ right) / depth, 1e9)
        y = np.where(depth > 1e-3, (d @ up) / depth, 1e9)
    hx, hy = half_size
    cover = _smooth_box(x, hx, soft) * _smooth_box(y, hy, soft)
    # Softboxes are brighter in the middle.
    falloff = 1.0 - 0.3 * np.clip((x / hx) ** 2 + (y / hy) ** 2, 0.0, 2.0) / 2.0
    return cover * falloff


def studio(width: int = 1024) -> Environment:
    """A photo studio: a dim grey room with soft rectangular area lights.

    A large key softbox front-left above the object (as seen from the default camera
    at +z), a weaker fill on the right, two narrow rim strips behind to the sides, an
    overhead panel, and a darker floor; the wall straight behind the object is plain.
    Peak panel radiance ≈ 7.
    """
    height = width // 2
    d = _texel_directions(width, height)
    y = d[..., 1]
    # Room: darker floor, slightly brighter walls near the horizon, dim ceiling.
    wall = 0.16 + 0.06 * np.exp(-((y / 0.25) ** 2))
    floor = 0.05 + 0.07 * np.clip(1.0 + y / 0.15, 0.0, 1.0)
    base = np.where(y >= 0, wall - 0.06 * y, floor)
    rgb = base[..., None] * np.array([1.0, 0.99, 0.97])
    panels = (
        ((-1.0, 0.85, 0.8), (0.55, 0.38), 7.0, (1.0, 0.97, 0.93)),  # key
        ((1.3, 0.25, 0.55), (0.42, 0.55), 2.2, (0.93, 0.96, 1.0)),  # fill
        ((0.95, 0.55, -0.75), (0.1, 0.45), 5.0, (1.0, 1.0, 1.0)),  # rim strip, back right
        ((-0.95, 0.55, -0.75), (0.1, 0.45), 3.5, (1.0, 1.0, 1.0)),  # rim strip, back left
        ((0.0, 1.0, 0.05), (0.6, 0.35), 2.5, (1.0, 1.0, 1.0)),  # overhead
    )
    for towards, half, power, tint in panels:
        cover = _panel(d, towards, half)
        rgb = rgb * (1.0 - cover[..., None]) + cover[..., None] * power * np.array(tint)
    return Environment(radiance=np.ascontiguousarray(rgb, dtype=np.float32), name="studio")


def sky(
    width: int = 1024,
    sun_elevation: float = 35.0,
    sun_azimuth: float = 135.0,
    sun_irradiance: float = 3.0,
) -> Environment:
    """A clear sky with a sun over a plain ground.

    Parameters
    ----------
    width
        Image width in texels (height = width / 2).
    sun_elevation, sun_azimuth
        Degrees; azimuth is measured from −z towards +x in the lat-long convention
        (135° puts the sun front-right of the default camera).
    sun_irradiance
        Irradiance of the sun disc at normal incidence (the sky itself adds ≈ 2.5).
    """
    height = width // 2
    d = _texel_directions(width, height)
    y = d[..., 1]
    el, az = np.radians(sun_elevation), np.radians(sun_azimuth)
    sun = np.array([np.cos(el) * np.sin(az), np.sin(el), -np.cos(el) * np.cos(az)])
    zenith = np.array([0.16, 0.32, 0.85])
    horizon = np.array([0.78, 0.86, 1.0])
    up = np.clip(y, 0.0, 1.0)[..., None]
    sky_rgb = zenith + (horizon - zenith) * (1.0 - up) ** 4
    angle = np.arccos(np.clip(d @ sun, -1.0, 1.0))
    glow = 0.9 * np.exp(-angle / 0.12) + 0.15 * np.exp(-angle / 0.6)
    sky_rgb = sky_rgb + glow[..., None] * np.array([1.0, 0.9, 0.7])
    ground = np.array([0.26, 0.23, 0.19])
    blend = np.clip(y / 0.02 + 0.5, 0.0, 1.0)[..., None]
    rgb = ground + (sky_rgb - ground) * blend
    # Sun disc of angular radius r with a soft limb; radiance set from its irradiance.
    r = np.radians(1.2)
    disc = np.clip((r - angle) / (0.25 * r) + 0.5, 0.0, 1.0)
    radiance_sun = sun_irradiance / (np.pi * r**2)
    rgb = rgb + disc[..., None] * radiance_sun * np.array([1.0, 0.96, 0.88])
    return Environment(radiance=np.ascontiguousarray(rgb, dtype=np.float32), name="sky")


def furnace(value: float = 1.0) -> Environment:
    """A uniform environment of radiance ``value`` in every direction."""
    rgb = np.full((32, 64, 3), value, dtype=np.float32)
    return Environment(radiance=rgb, name="furnace")


def none() -> Environment:
    """No environment light (black)."""
    return Environment(radiance=np.zeros((4, 8, 3), dtype=np.float32), name="none")


@dataclass(frozen=True, eq=False)
class SamplingTables:
    """Tables for sampling an environment proportionally to luminance·sin θ.

    Attributes
    ----------
    pdf_uv
        Density over [0, 1]² per texel, shape (H, W), float32.
    marginal_cdf
        CDF over rows, shape (H + 1,), float32, from 0 to 1.
    conditional_cdf
        CDF over columns of each row, shape (H, W + 1), float32.
    """

    pdf_uv: npt.NDArray[np.float32]
    marginal_cdf: npt.NDArray[np.float32]
    conditional_cdf: npt.NDArray[np.float32]


def importance_tables(radiance: npt.NDArray[np.float32]) -> SamplingTables:
    """Build the sampling tables of a lat-long image (see the module docstring).

    A black image gives uniform tables (the renderer then skips image lighting).
    """
    height, width = radiance.shape[:2]
    lum = np.asarray(radiance, dtype=np.float64) @ LUMINANCE
    theta = (np.arange(height) + 0.5) / height * np.pi
    f = np.maximum(lum, 0.0) * np.sin(theta)[:, None]
    total = float(f.sum())
    if not np.isfinite(total) or total <= 0:
        f = np.broadcast_to(np.sin(theta)[:, None], (height, width)).copy()
        total = float(f.sum())
    rows = f.sum(axis=1)
    cond = np.zeros((height, width + 1))
    np.cumsum(f, axis=1, out=cond[:, 1:])
    empty = rows <= 0
    cond[~empty] /= rows[~empty, None]
    cond[empty] = np.linspace(0.0, 1.0, width + 1)
    cond[:, -1] = 1.0
    marg = np.zeros(height + 1)
    np.cumsum(rows, out=marg[1:])
    marg /= marg[-1]
    marg[-1] = 1.0
    pdf = f / (total / (height * width))
    return SamplingTables(
        pdf_uv=pdf.astype(np.float32),
        marginal_cdf=marg.astype(np.float32),
        conditional_cdf=cond.astype(np.float32),
    )


# --- files -------------------------------------------------------------------------

_HDR_MAGIC = (b"#?RADIANCE", b"#?RGBE")


def _rgbe_to_float(rgbe: npt.NDArray[np.uint8]) -> npt.NDArray[np.float32]:
    e = rgbe[..., 3].astype(np.int32)
    scale = np.where(e > 0, np.ldexp(1.0, e - 136), 0.0)  # 2^(e−128) / 256
    return (rgbe[..., :3].astype(np.float64) * scale[..., None]).astype(np.float32)


def _float_to_rgbe(rgb: npt.NDArray[np.float32]) -> npt.NDArray[np.uint8]:
    v = np.asarray(rgb, dtype=np.float64)
    peak = v.max(axis=-1)
    mant, exp = np.frexp(peak)
    out = np.zeros((*v.shape[:-1], 4), dtype=np.uint8)
    ok = peak > 1e-32
    scale = np.where(ok, mant * 256.0 / np.where(ok, peak, 1.0), 0.0)
    out[..., :3] = np.clip(np.floor(v * scale[..., None] + 0.5), 0, 255).astype(np.uint8)
    out[..., 3] = np.where(ok, np.clip(exp + 128, 0, 255), 0).astype(np.uint8)
    return out


def _decode_scanline(buf: bytes, pos: int, width: int, path: Path) -> tuple[bytes, int]:
    """One RGBE scanline (new run-length or flat encoding) → 4·width bytes."""
    if 8 <= width < 32768 and buf[pos : pos + 2] == b"\x02\x02" and (buf[pos + 2] & 0x80) == 0:
        if (buf[pos + 2] << 8 | buf[pos + 3]) != width:
            raise InputError(f"{path}: corrupt run-length scanline (width mismatch)")
        pos += 4
        channels = []
        for _ in range(4):
            parts: list[bytes] = []
            filled = 0
            while filled < width:
                if pos >= len(buf):
                    raise InputError(f"{path}: truncated .hdr data")
                count = buf[pos]
                if count > 128:
                    count -= 128
                    parts.append(buf[pos + 1 : pos + 2] * count)
                    pos += 2
                else:
                    if count == 0:
                        raise InputError(f"{path}: corrupt run-length scanline (zero run)")
                    parts.append(buf[pos + 1 : pos + 1 + count])
                    pos += 1 + count
                filled += count
            chan = b"".join(parts)
            if len(chan) != width:
                raise InputError(f"{path}: corrupt run-length scanline (overrun)")
            channels.append(chan)
        planes = np.frombuffer(b"".join(channels), dtype=np.uint8).reshape(4, width)
        return planes.T.tobytes(), pos
    # Flat pixels, possibly with old-style runs (1, 1, 1, n) repeating the last pixel.
    flat = np.frombuffer(buf[pos : pos + 4 * width], dtype=np.uint8)
    if flat.size == 4 * width:
        px4 = flat.reshape(width, 4)
        if not np.any((px4[:, 0] == 1) & (px4[:, 1] == 1) & (px4[:, 2] == 1)):
            return flat.tobytes(), pos + 4 * width
    out = bytearray()
    shift = 0
    while len(out) < 4 * width:
        px = buf[pos : pos + 4]
        if len(px) < 4:
            raise InputError(f"{path}: truncated .hdr data")
        pos += 4
        if px[0] == 1 and px[1] == 1 and px[2] == 1 and out:
            out += bytes(out[-4:]) * (px[3] << shift)
            shift += 8
        else:
            out += px
            shift = 0
    if len(out) != 4 * width:
        raise InputError(f"{path}: corrupt .hdr scanline (run overrun)")
    return bytes(out), pos


def read_hdr(path: str | os.PathLike[str]) -> npt.NDArray[np.float32]:
    """Read a Radiance RGBE ``.hdr`` image.

    Returns
    -------
    ndarray of float32
        Linear RGB, shape (H, W, 3), first row at the top.

    Raises
    ------
    InputError
        If the file is missing, not RGBE (XYZE is refused) or corrupt.
    """
    p = Path(path)
    try:
        buf = p.read_bytes()
    except OSError as exc:
        raise InputError(f"{p}: cannot read ({exc.strerror or exc})") from None
    if not buf.startswith(_HDR_MAGIC):
        raise InputError(f"{p}: not a Radiance .hdr file (missing #?RADIANCE header)")
    header_end = buf.find(b"\n\n")
    if header_end < 0:
        raise InputError(f"{p}: .hdr header not terminated")
    header = buf[:header_end].decode("latin-1").splitlines()
    exposure = 1.0
    for line in header[1:]:
        if line.startswith("FORMAT=") and line.strip() != "FORMAT=32-bit_rle_rgbe":
            raise InputError(f"{p}: unsupported .hdr format {line.strip()[7:]!r} (need RGBE)")
        if line.startswith("EXPOSURE="):
            try:
                exposure *= float(line[9:])
            except ValueError:
                raise InputError(f"{p}: bad EXPOSURE line in .hdr header") from None
    res_end = buf.find(b"\n", header_end + 2)
    res = buf[header_end + 2 : res_end].decode("latin-1").strip()
    m = re.fullmatch(r"([-+])Y\s+(\d+)\s+([-+])X\s+(\d+)", res)
    if m is None:
        raise InputError(f"{p}: unsupported .hdr resolution line {res!r}")
    height, width = int(m.group(2)), int(m.group(4))
    if height <= 0 or width <= 0 or height * width > 1 << 28:
        raise InputError(f"{p}: bad .hdr size {width}x{height}")
    pos = res_end + 1
    rows = []
    for _ in range(height):
        row, pos = _decode_scanline(buf, pos, width, p)
        rows.append(row)
    rgbe = np.frombuffer(b"".join(rows), dtype=np.uint8).reshape(height, width, 4)
    img = _rgbe_to_float(rgbe)
    if m.group(1) == "+":
        img = img[::-1]
    if m.group(3) == "-":
        img = img[:, ::-1]
    if exposure > 0 and exposure != 1.0:
        img = img / np.float32(exposure)
    return np.ascontiguousarray(img)


def _encode_channel(data: npt.NDArray[np.uint8]) -> bytes:
    out = bytearray()
    n = len(data)
    i = 0
    while i < n:
        # A run of at least 3 equal bytes is worth a repeat code.
        j = i
        while j < n and j - i < 127 and data[j] == data[i]:
            j += 1
        if j - i >= 3:
            out += bytes((128 + j - i, int(data[i])))
            i = j
            continue
        start = i
        while i < n and i - start < 128:
            if i + 2 < n and data[i] == data[i + 1] == data[i + 2]:
                break
            i += 1
        out += bytes((i - start,)) + data[start:i].tobytes()
    return bytes(out)


def write_hdr(path: str | os.PathLike[str], image: npt.ArrayLike, *, rle: bool = True) -> None:
    """Write a linear RGB image (H, W, 3) as a Radiance ``.hdr`` (RGBE) file.

    Parameters
    ----------
    path
        Destination (written in place).
    image
        Finite values ≥ 0; first row at the top.
    rle
        Use the run-length scanline encoding (as most writers do); else flat pixels.
    """
    img = np.asarray(image, dtype=np.float32)
    if img.ndim != 3 or img.shape[2] != 3:
        raise InputError(f"image must have shape (H, W, 3), found {img.shape}")
    if not np.all(np.isfinite(img)) or img.min() < 0:
        raise InputError("image values must be finite and >= 0")
    height, width = img.shape[:2]
    rgbe = _float_to_rgbe(img)
    chunks = [f"#?RADIANCE\nFORMAT=32-bit_rle_rgbe\n\n-Y {height} +X {width}\n".encode()]
    use_rle = rle and 8 <= width < 32768
    for row in rgbe:
        if use_rle:
            chunks.append(bytes((2, 2, width >> 8, width & 255)))
            chunks.extend(_encode_channel(row[:, c]) for c in range(4))
        else:
            chunks.append(row.tobytes())
    fileio.write_bytes(path, b"".join(chunks))


def read_exr(path: str | os.PathLike[str]) -> npt.NDArray[np.float32]:
    """Read the RGB (or Y) channels of an OpenEXR image as float32 (H, W, 3)."""
    import OpenEXR

    p = Path(path)
    try:
        with OpenEXR.File(str(p), separate_channels=True) as f:
            channels = {name: np.asarray(ch.pixels) for name, ch in f.channels().items()}
    except Exception as exc:  # the binding raises plain exceptions for bad files
        raise InputError(f"{p}: cannot read OpenEXR file ({exc})") from None
    names = {n.split(".")[-1].upper(): n for n in channels}
    if all(c in names for c in "RGB"):
        img = np.stack([channels[names[c]] for c in "RGB"], axis=-1)
    elif "Y" in names:
        img = np.repeat(channels[names["Y"]][..., None], 3, axis=-1)
    else:
        raise InputError(f"{p}: no R, G, B (or Y) channels, found {sorted(channels)}")
    return np.ascontiguousarray(img, dtype=np.float32)


def finite_float32(image: npt.ArrayLike, what: str = "image") -> npt.NDArray[np.float32]:
    """``image`` as float32 with every value finite.

    Values beyond the float32 range (±3.4e38, e.g. from an extremely bright light) are
    clamped to it; NaN cannot be given a meaningful value and is refused.

    Raises
    ------
    InputError
        If the image holds NaN.
    """
    data = np.asarray(image)
    if np.isnan(data).any():
        raise InputError(f"{what} holds NaN values (inputs too extreme to render)")
    limit = float(np.finfo(np.float32).max)
    with np.errstate(over="ignore", invalid="ignore"):
        clipped = np.clip(data, -limit, limit)
    return np.ascontiguousarray(clipped, dtype=np.float32)


def write_exr_to(path: str | os.PathLike[str], image: npt.ArrayLike) -> None:
    """Write an RGB image (H, W, 3) as an OpenEXR file at ``path`` directly (no rename).

    Values are clamped to the float32 range (:func:`finite_float32`); used on the
    temporary file of :func:`brdfedit.fileio.write_file`.
    """
    import OpenEXR

    img = finite_float32(image, f"{path}: image")
    if img.ndim != 3 or img.shape[2] != 3:
        raise InputError(f"image must have shape (H, W, 3), found {img.shape}")
    header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}
    with OpenEXR.File(header, {"RGB": img}) as f:
        f.write(str(path))


def write_exr(path: str | os.PathLike[str], image: npt.ArrayLike, overwrite: bool = True) -> None:
    """Write a float32 RGB image (H, W, 3) as an OpenEXR file (ZIP-compressed), atomically.

    Values beyond the float32 range are clamped to it, so the file holds no Inf.
    """
    fileio.write_file(path, lambda tmp: write_exr_to(tmp, image), overwrite)


def _read_ldr(path: Path) -> npt.NDArray[np.float32]:
    from PIL import Image, UnidentifiedImageError

    try:
        with Image.open(path) as im:
            arr = np.asarray(im.convert("RGB"), dtype=np.float64) / 255.0
    except (OSError, UnidentifiedImageError) as exc:
        raise InputError(f"{path}: cannot read image ({exc})") from None
    linear = np.where(arr <= 0.04045, arr / 12.92, ((arr + 0.055) / 1.055) ** 2.4)
    return linear.astype(np.float32)


def _downsample(img: npt.NDArray[np.float32], max_width: int) -> npt.NDArray[np.float32]:
    while img.shape[1] > max_width and img.shape[0] >= 2:
        h, w = img.shape[0] // 2 * 2, img.shape[1] // 2 * 2
        img = img[:h, :w].reshape(h // 2, 2, w // 2, 2, 3).mean(axis=(1, 3), dtype=np.float32)
    return img


def load_environment(path: str | os.PathLike[str]) -> Environment:
    """Read a lat-long environment image (.hdr, .exr, or an 8-bit sRGB image).

    Images wider than 4096 texels are box-filtered down; negative values clamp to 0.

    Raises
    ------
    InputError
        If the file is missing, unreadable, or holds non-finite values.
    """
    p = Path(path)
    if not p.is_file():
        raise InputError(f"{p}: environment image not found")
    suffix = p.suffix.lower()
    if suffix == ".hdr":
        img = read_hdr(p)
    elif suffix == ".exr":
        img = read_exr(p)
    else:
        img = _read_ldr(p)
    if img.shape[0] < 2 or img.shape[1] < 2:
        raise InputError(f"{p}: environment image too small ({img.shape[1]}x{img.shape[0]})")
    if not np.all(np.isfinite(img)):
        raise InputError(f"{p}: environment image holds NaN or Inf values")
    from .texture import MAX_RENDER_VALUE

    peak = float(np.max(img))
    if peak > MAX_RENDER_VALUE:
        raise InputError(
            f"{p}: environment radiance up to {peak:.3g} is beyond what the renderer takes "
            f"({MAX_RENDER_VALUE:g}); scale the image down"
        )
    img = _downsample(np.maximum(img, 0.0), _MAX_WIDTH)
    return Environment(radiance=np.ascontiguousarray(img, dtype=np.float32), name=p.name)


@functools.lru_cache(maxsize=8)
def _named(name: str) -> Environment:
    builders = {"studio": studio, "sky": sky, "furnace": furnace, "none": none}
    env = builders[name]()
    env.radiance.setflags(write=False)  # shared between callers
    return env


def environment_from_spec(spec: str | os.PathLike[str] | Environment | None) -> Environment:
    """An environment from a name (studio, sky, furnace, none), a path, or an instance.

    Named environments are built once per process and shared (read-only arrays).
    """
    if isinstance(spec, Environment):
        return spec
    if spec is None:
        return _named("none")
    text = os.fspath(spec)
    if text in ENVIRONMENT_NAMES:
        return _named(text)
    return load_environment(text)
