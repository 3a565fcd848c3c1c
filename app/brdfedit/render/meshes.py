"""Triangle meshes for the renderer: a UV sphere, the Utah teapot and user meshes.

Every mesh is y-up, centred on the origin and (unless told otherwise) scaled so that
its farthest vertex is at distance 1, so one camera framing fits them all. Normals are
per vertex; triangles are wound counter-clockwise around them, so the renderer can
tell from ``gl_FrontFacing`` which side it sees and shade both sides.
"""

from __future__ import annotations

import functools
import io
import logging
import os
import re
import stat
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from .. import fileio
from ..errors import InputError
from . import teapot_data

__all__ = [
    "MAX_COORDINATE",
    "MESH_NAMES",
    "Mesh",
    "load_mesh",
    "mesh_from_spec",
    "teapot",
    "uv_sphere",
]

log = logging.getLogger(__name__)

#: Names accepted by :func:`mesh_from_spec` besides a file path.
MESH_NAMES: tuple[str, ...] = ("sphere", "teapot")
#: Largest vertex coordinate a mesh file may hold (any unit): the float32 range of the
#: GPU and of most mesh formats, with room for the centring and scaling that follow
#: (1e308 overflowed them into NaN, with eight RuntimeWarnings and no object drawn).
MAX_COORDINATE = 1e30


@dataclass(frozen=True, eq=False)
class Mesh:
    """An indexed triangle mesh.

    Attributes
    ----------
    positions
        Vertex positions, shape (n, 3), float32.
    normals
        Unit vertex normals, shape (n, 3), float32.
    triangles
        Vertex indices, shape (m, 3), uint32, counter-clockwise around the normals.
    name
        What it is ("sphere", "teapot" or the file name).
    """

    positions: npt.NDArray[np.float32]
    normals: npt.NDArray[np.float32]
    triangles: npt.NDArray[np.uint32]
    name: str = "mesh"

    @property
    def radius(self) -> float:
        """Distance of the farthest vertex from the origin."""
        return float(np.sqrt(np.max(np.sum(self.positions.astype(np.float64) ** 2, axis=1))))


def _unit(v: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
    length = np.linalg.norm(v, axis=-1, keepdims=True)
    return v / np.maximum(length, 1e-30)


def _orient(
    positions: npt.NDArray[np.float64],
    normals: npt.NDArray[np.float64],
    tris: npt.NDArray[np.int64],
) -> npt.NDArray[np.int64]:
    """Swap the winding of triangles whose face normal opposes their vertex normals."""
    a, b, c = (positions[tris[:, k]] for k in range(3))
    face = np.cross(b - a, c - a)
    mean_normal = normals[tris].sum(axis=1)
    flip = np.sum(face * mean_normal, axis=1) < 0
    out = tris.copy()
    out[flip, 1], out[flip, 2] = tris[flip, 2], tris[flip, 1]
    return out


def _finish(
    positions: npt.NDArray[np.float64],
    normals: npt.NDArray[np.float64],
    tris: npt.NDArray[np.int64],
    name: str,
    normalize: bool,
) -> Mesh:
    if normalize:
        lo, hi = positions.min(axis=0), positions.max(axis=0)
        positions = positions - 0.5 * (lo + hi)
        radius = float(np.sqrt(np.max(np.sum(positions**2, axis=1))))
        if radius <= 0:
            raise InputError(f"{name}: mesh has no extent")
        positions = positions / radius
    normals = _unit(normals)
    tris = _orient(positions, normals, tris)
    return Mesh(
        positions=np.ascontiguousarray(positions, dtype=np.float32),
        normals=np.ascontiguousarray(normals, dtype=np.float32),
        triangles=np.ascontiguousarray(tris, dtype=np.uint32),
        name=name,
    )


def uv_sphere(n_lat: int = 96, n_lon: int = 192) -> Mesh:
    """The unit sphere at the origin as a latitude/longitude grid.

    Parameters
    ----------
    n_lat, n_lon
        Number of bands in latitude (≥ 2) and longitude (≥ 3). The default keeps the
        polygon within 1.4·10⁻⁴ of the true sphere, below a pixel at 2048².

    Returns
    -------
    Mesh
        Positions equal the normals (radius 1, not renormalised).
    """
    if n_lat < 2 or n_lon < 3:
        raise InputError(f"sphere needs n_lat >= 2 and n_lon >= 3, got {n_lat}, {n_lon}")
    theta = np.linspace(0.0, np.pi, n_lat + 1)
    phi = np.linspace(0.0, 2 * np.pi, n_lon + 1)
    t, p = np.meshgrid(theta, phi, indexing="ij")
    pos = np.stack([np.sin(t) * np.sin(p), np.cos(t), np.sin(t) * np.cos(p)], axis=-1)
    pos = pos.reshape(-1, 3)
    idx = np.arange((n_lat + 1) * (n_lon + 1)).reshape(n_lat + 1, n_lon + 1)
    a, b = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel()
    c, d = idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
    tris = np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])
    # Drop the zero-area triangles at the poles.
    pa, pb, pc = pos[tris[:, 0]], pos[tris[:, 1]], pos[tris[:, 2]]
    area = np.linalg.norm(np.cross(pb - pa, pc - pa), axis=1)
    tris = tris[area > 1e-12]
    return _finish(pos, pos.copy(), tris, "sphere", normalize=False)


def _bernstein(t: npt.NDArray[np.float64]) -> tuple[npt.NDArray[np.float64], ...]:
    """Cubic Bernstein basis and its derivative at ``t``, each of shape (len(t), 4)."""
    s = 1.0 - t
    basis = np.stack([s**3, 3 * t * s**2, 3 * t**2 * s, t**3], axis=-1)
    deriv = np.stack([-3 * s**2, 3 * s**2 - 6 * t * s, 6 * t * s - 3 * t**2, 3 * t**2], axis=-1)
    return basis, deriv


def _patch_eval(
    cp: npt.NDArray[np.float64], u: npt.NDArray[np.float64], v: npt.NDArray[np.float64]
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """Point and partial derivatives of Bézier patches on a u×v grid.

    ``cp`` has shape (p, 4, 4, 3); results have shape (p, len(u), len(v), 3).
    """
    bu, du = _bernstein(u)
    bv, dv = _bernstein(v)
    point = np.einsum("ui,vj,pijk->puvk", bu, bv, cp)
    d_u = np.einsum("ui,vj,pijk->puvk", du, bv, cp)
    d_v = np.einsum("ui,vj,pijk->puvk", bu, dv, cp)
    return point, d_u, d_v


def teapot(subdivisions: int = 14, *, normalize: bool = True) -> Mesh:
    """The Utah teapot tessellated from Newell's 32 Bézier patches.

    Parameters
    ----------
    subdivisions
        Quads per patch side (≥ 1); 14 gives 12,544 triangles.
    normalize
        Centre and scale to radius 1 (else the data's units, y-up).

    Returns
    -------
    Mesh
        y-up (the data's z becomes y), spout towards +x, normalised to radius 1.

    Notes
    -----
    The lid's knob and the bottom collapse a whole row of control points into one
    point, where ∂P/∂v vanishes and the cross product of the partials is zero. There
    the normal is taken a small step inside the patch (its limit), which is the
    axis for both cusps. Patches are not consistently oriented in the data; winding
    follows each vertex normal, and the renderer shades both sides.
    """
    if subdivisions < 1:
        raise InputError(f"teapot subdivisions must be >= 1, got {subdivisions}")
    cp = teapot_data.patch_control_points()
    cp = cp[..., [0, 2, 1]] * np.array([1.0, 1.0, -1.0])  # z-up → y-up, keeping handedness
    t = np.linspace(0.0, 1.0, subdivisions + 1)
    point, d_u, d_v = _patch_eval(cp, t, t)
    normal = np.cross(d_u, d_v)
    length = np.linalg.norm(normal, axis=-1)
    scale = np.linalg.norm(d_u, axis=-1) * np.linalg.norm(d_v, axis=-1)
    degenerate = length <= 1e-6 * np.maximum(scale, 1e-12) + 1e-12
    if np.any(degenerate):
        # Limit normal: evaluate just inside the patch.
        eps = 1e-4
        tin = np.clip(t, eps, 1.0 - eps)
        _, du_in, dv_in = _patch_eval(cp, tin, tin)
        normal = np.where(degenerate[..., None], np.cross(du_in, dv_in), normal)
    n_p, n = cp.shape[0], subdivisions + 1
    positions = point.reshape(-1, 3)
    normals = normal.reshape(-1, 3)
    idx = np.arange(n_p * n * n).reshape(n_p, n, n)
    a, b = idx[:, :-1, :-1].ravel(), idx[:, 1:, :-1].ravel()
    c, d = idx[:, 1:, 1:].ravel(), idx[:, :-1, 1:].ravel()
    tris = np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])
    pa, pb, pc = positions[tris[:, 0]], positions[tris[:, 1]], positions[tris[:, 2]]
    area = np.linalg.norm(np.cross(pb - pa, pc - pa), axis=1)
    tris = tris[area > 1e-14]
    return _finish(positions, normals, tris, "teapot", normalize=normalize)


#: Bytes read from the start of a PLY file to find its header.
_PLY_HEADER_BYTES = 1 << 16
#: numpy's message for a face that names a vertex the file does not have.
_INDEX_RE = re.compile(r"index (-?\d+) is out of bounds for axis 0 with size (\d+)")


def _obj_face_problem(p: Path) -> str | None:
    """The first OBJ face corner that names no vertex, described; None if all do."""
    n = 0
    try:
        with p.open(encoding="utf-8", errors="replace") as fh:
            for lineno, line in enumerate(fh, 1):
                parts = line.split()
                if parts and parts[0] == "v":
                    n += 1
                if not parts or parts[0] != "f":
                    continue
                for corner in parts[1:]:
                    text = corner.split("/")[0]
                    try:
                        index = int(text)
                    except ValueError:
                        return (
                            f"bad OBJ face on line {lineno}: expected vertex numbers, "
                            f"found {corner!r}"
                        )
                    # OBJ counts from 1; a negative index counts back from the last vertex.
                    resolved = index if index > 0 else n + index + 1
                    if not 1 <= resolved <= n:
                        return (
                            f"bad OBJ face on line {lineno}: expected vertex numbers 1..{n} (or "
                            f"-{n}..-1: {n} vertices come before it), found {index}"
                        )
    except OSError as exc:
        log.debug("%s not scanned for bad faces: %s", p, exc)
    return None


def _ply_header_problem(p: Path) -> str | None:
    """What is wrong with a PLY file's header (magic, end, vertex x/y/z); None if fine."""
    try:
        with p.open("rb") as fh:
            head = fh.read(_PLY_HEADER_BYTES)
    except OSError as exc:
        log.debug("%s: PLY header not read: %s", p, exc)
        return None
    first = head.split(b"\n", 1)[0].strip().decode("ascii", "replace")
    if first != "ply":
        return f"bad PLY header: expected 'ply' on the first line, found {first[:40]!r}"
    end = head.find(b"end_header")
    lines = head[: end if end >= 0 else len(head)].decode("ascii", "replace").splitlines()
    if end < 0:
        return (
            f"bad PLY header: expected a header ending in 'end_header', found {len(lines)} "
            "lines without it (truncated?)"
        )
    element, props = "", []
    for line in lines:
        words = line.split()
        if words[:1] == ["element"] and len(words) >= 2:
            if element == "vertex":
                break
            element = words[1]
        elif words[:1] == ["property"] and element == "vertex":
            props.append(words[-1])
    if element != "vertex":
        return "bad PLY header: expected an 'element vertex N' line, found none"
    missing = [axis for axis in ("x", "y", "z") if axis not in props]
    if missing:
        return (
            f"bad PLY header: expected vertex properties x, y, z, found "
            f"{', '.join(props) or 'none'}"
        )
    return None


def _why_unreadable(p: Path, exc: Exception) -> str:
    """One line saying what is wrong with a mesh file trimesh could not read."""
    suffix = p.suffix.lower()
    problem = None
    if suffix == ".obj":
        problem = _obj_face_problem(p)
    elif suffix == ".ply":
        problem = _ply_header_problem(p)
    if problem is not None:
        return problem
    found = _INDEX_RE.search(str(exc))
    if found is not None:
        n = int(found.group(2))
        return (
            f"bad mesh: expected faces with vertex indices 0..{n - 1} ({n} vertices), "
            f"found {found.group(1)}"
        )
    text = str(exc).strip().splitlines()
    detail = f"{type(exc).__name__}: {text[0]}" if text else type(exc).__name__
    return f"cannot read mesh ({detail})"


def load_mesh(path: str | os.PathLike[str], *, normalize: bool = True) -> Mesh:
    """Read a user mesh (OBJ, PLY, STL, glTF/GLB, OFF, …) through trimesh.

    Parameters
    ----------
    path
        Mesh file; a scene is flattened into one mesh.
    normalize
        Centre the bounding box on the origin and scale the farthest vertex to 1.

    Raises
    ------
    InputError
        If the file is missing, unreadable or holds no triangles.
    """
    import trimesh  # imported lazily: loading it costs a noticeable fraction of a second

    p = Path(path)
    if not os.fspath(path):
        raise InputError("mesh: empty file name")
    try:
        mode = p.stat().st_mode
    except FileNotFoundError:
        raise InputError(f"{p}: mesh file not found") from None
    except OSError as exc:
        raise InputError(f"{p}: cannot read mesh ({exc.strerror or exc})") from None
    if not stat.S_ISREG(mode):
        # A folder, FIFO or /dev/zero is there, not missing: say what it is.
        raise InputError(f"{p}: expected a mesh file, found {fileio.kind_of(mode)}")
    try:
        # Extreme coordinates overflow in trimesh's vertex merging: refused below, once.
        with warnings.catch_warnings(), np.errstate(all="ignore"):
            warnings.simplefilter("ignore", RuntimeWarning)
            loaded = _trimesh_load(p)
    except Exception as exc:  # trimesh raises many exception types for bad files
        raise InputError(f"{p}: {_why_unreadable(p, exc)}") from None
    if not isinstance(loaded, trimesh.Trimesh) or len(loaded.faces) == 0:
        raise InputError(f"{p}: no triangles found in the mesh file")
    positions = np.asarray(loaded.vertices, dtype=np.float64)
    tris = np.asarray(loaded.faces, dtype=np.int64)
    if not np.all(np.isfinite(positions)):
        raise InputError(f"{p}: mesh has non-finite vertex positions")
    peak = float(np.max(np.abs(positions))) if positions.size else 0.0
    if peak > MAX_COORDINATE:
        raise InputError(
            f"{p}: vertex coordinates up to {peak:.3g}, beyond what can be drawn "
            f"(at most {MAX_COORDINATE:g} in magnitude)"
        )
    normals = np.array(loaded.vertex_normals, dtype=np.float64)  # a writable copy
    bad = ~np.all(np.isfinite(normals), axis=1) | (np.linalg.norm(normals, axis=1) < 1e-12)
    normals[bad] = (0.0, 1.0, 0.0)
    return _finish(positions, normals, tris, p.name, normalize=normalize)


def _trimesh_load(p: Path) -> Any:
    """``trimesh.load`` of ``p``; a binary STL whose 80-byte free-text header is not
    UTF-8 is read again with a blank header (trimesh would guess its encoding with
    charset_normalizer, which is not a dependency: "No module named ...")."""
    import trimesh

    try:
        return trimesh.load(p, force="mesh", process=True)
    except ModuleNotFoundError as exc:
        data = bytearray(p.read_bytes())
        if exc.name != "charset_normalizer" or p.suffix.lower() != ".stl" or len(data) < 84:
            raise ValueError("the file's text is not UTF-8") from None
        log.info("%s: STL header is not UTF-8; read with a blank header", p)
        data[:80] = b" " * 80
        try:
            return trimesh.load(
                io.BytesIO(bytes(data)), file_type="stl", force="mesh", process=True
            )
        except ModuleNotFoundError:
            raise ValueError("the file's text is not UTF-8") from None


@functools.lru_cache(maxsize=4)
def _named(name: str) -> Mesh:
    mesh = uv_sphere() if name == "sphere" else teapot()
    for arr in (mesh.positions, mesh.normals, mesh.triangles):
        arr.setflags(write=False)  # shared between callers
    return mesh


def mesh_from_spec(spec: str | os.PathLike[str] | Mesh) -> Mesh:
    """A mesh from a name (``"sphere"``, ``"teapot"``), a file path or a :class:`Mesh`.

    Named meshes are built once per process and shared (read-only arrays).
    """
    if isinstance(spec, Mesh):
        return spec
    text = os.fspath(spec)
    if text in MESH_NAMES:
        return _named(text)
    return load_mesh(text)
