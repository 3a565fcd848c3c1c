"""Plain numpy references for the renderer tests.

- :func:`trilinear_lookup`: the BRDF of a MERL table for direction pairs, with the
  angles from :func:`brdfedit.merl.directions_to_half_diff` and trilinear
  interpolation between bin samples (θ clamped, φd wrapped) — the interpolation the
  shader is meant to perform, written independently of it.
- :func:`ortho_sphere`: normals of the unit sphere at the pixel centres of the
  orthographic contract view ([−1, 1]², looking along −z, first row at the top).
- :func:`to_local`: directions in a frame where a given normal is +z.
- :func:`directional_albedo`: ∫ f(wi, wo) cos θi dωi by quadrature.
- Analytic tables tabulated on the MERL grid at the bin reference angles.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from brdfedit import merl

__all__ = [
    "directional_albedo",
    "ggx_table",
    "ortho_sphere",
    "probe_table",
    "render_sphere_reference",
    "to_local",
    "trilinear_lookup",
]

Array = npt.NDArray[np.float64]


def trilinear_lookup(table: npt.ArrayLike, wi: npt.ArrayLike, wo: npt.ArrayLike) -> Array:
    """BRDF values (..., 3) for local directions (n = +z), trilinear between samples.

    Sample i of each axis sits at continuous coordinate i: uh = sqrt(θh/(π/2))·90,
    ud = θd/(π/2)·90, up = φd/π·180 (φd mod π).
    """
    t = np.asarray(table, dtype=np.float64)
    a = np.asarray(wi, dtype=np.float64)
    b = np.asarray(wo, dtype=np.float64)
    th, td, pd = merl.directions_to_half_diff(a, b)
    uh = np.clip(np.sqrt(np.clip(th, 0, None) / (np.pi / 2)) * 90.0, 0.0, 89.0)
    ud = np.clip(td / (np.pi / 2) * 90.0, 0.0, 89.0)
    up = np.mod(np.mod(pd, np.pi) / np.pi * 180.0, 180.0)
    h0 = np.minimum(np.floor(uh).astype(np.int64), 88)
    d0 = np.minimum(np.floor(ud).astype(np.int64), 88)
    p0 = np.floor(up).astype(np.int64) % 180
    fh, fd, fp = uh - h0, ud - d0, up - np.floor(up)
    out = np.zeros((*th.shape, 3))
    for dh, wh in ((0, 1 - fh), (1, fh)):
        for dd, wd in ((0, 1 - fd), (1, fd)):
            for dp, wp in ((0, 1 - fp), (1, fp)):
                vals = t[:, h0 + dh, d0 + dd, (p0 + dp) % 180]
                out += np.moveaxis(vals, 0, -1) * (wh * wd * wp)[..., None]
    above = (a[..., 2] > 0) & (b[..., 2] > 0)
    return np.where(above[..., None], np.maximum(out, 0.0), 0.0)


def ortho_sphere(size: int) -> tuple[Array, npt.NDArray[np.bool_], Array]:
    """Unit-sphere normals at pixel centres of the orthographic contract view.

    Returns
    -------
    normals
        (size, size, 3); zero outside the disc.
    inside
        (size, size) True inside the disc.
    radius
        (size, size) distance of the pixel centre from the image centre, in [−1, 1] units.
    """
    c = (np.arange(size) + 0.5) / size * 2.0 - 1.0
    x = c[None, :].repeat(size, 0)
    y = -c[:, None].repeat(size, 1)  # first row at the top (+y)
    r2 = x**2 + y**2
    inside = r2 < 1.0
    z = np.sqrt(np.clip(1.0 - r2, 0.0, None))
    normals = np.stack([x, y, z], axis=-1) * inside[..., None]
    return normals, inside, np.sqrt(r2)


def to_local(n: Array, *dirs: Array) -> list[Array]:
    """Express world directions in a frame whose +z is the unit normal ``n`` (..., 3)."""
    helper = np.where(np.abs(n[..., :1]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
    helper = np.broadcast_to(helper, n.shape)
    t = np.cross(helper, n)
    t /= np.linalg.norm(t, axis=-1, keepdims=True)
    b = np.cross(n, t)
    return [np.stack([np.sum(d * t, -1), np.sum(d * b, -1), np.sum(d * n, -1)], -1) for d in dirs]


def render_sphere_reference(
    table: npt.ArrayLike, size: int, light: npt.ArrayLike, intensity: float = 1.0
) -> tuple[Array, npt.NDArray[np.bool_], Array]:
    """Radiance of the orthographic unit sphere under one directional light.

    Returns (image (size, size, 3), inside mask, pixel radius).
    """
    normals, inside, radius = ortho_sphere(size)
    l_dir = np.asarray(light, dtype=np.float64)
    l_dir = l_dir / np.linalg.norm(l_dir)
    n = np.where(inside[..., None], normals, [[0.0, 0.0, 1.0]])
    wi = np.broadcast_to(l_dir, n.shape)
    wo = np.broadcast_to(np.array([0.0, 0.0, 1.0]), n.shape)
    wi_l, wo_l = to_local(n, wi, wo)
    f = trilinear_lookup(table, wi_l, wo_l)
    cos_i = np.clip(np.sum(n * l_dir, -1), 0.0, None)
    img = f * (cos_i * intensity)[..., None] * inside[..., None]
    return img, inside, radius


def directional_albedo(
    table: npt.ArrayLike, theta_o: npt.ArrayLike, n_mu: int = 128, n_phi: int = 128
) -> Array:
    """∫ f(wi, wo) cos θi dωi for outgoing polar angles ``theta_o`` (k,) → (k, 3).

    Midpoint rule over μ = cos θi ∈ (0, 1) and φi ∈ (0, π) (doubled: the integrand
    is symmetric in φi for wo in the xz-plane).
    """
    to = np.asarray(theta_o, dtype=np.float64)
    mu = (np.arange(n_mu) + 0.5) / n_mu
    phi = (np.arange(n_phi) + 0.5) / n_phi * np.pi
    m, p = np.meshgrid(mu, phi, indexing="ij")
    s = np.sqrt(1.0 - m**2)
    wi = np.stack([s * np.cos(p), s * np.sin(p), m], -1)
    out = np.empty((to.size, 3))
    for k, angle in enumerate(to.ravel()):
        wo = np.broadcast_to([np.sin(angle), 0.0, np.cos(angle)], wi.shape)
        f = trilinear_lookup(table, wi, wo)
        out[k] = 2.0 * np.sum(f * m[..., None], axis=(0, 1)) * (1.0 / n_mu) * (np.pi / n_phi)
    return out


def _grid_directions() -> tuple[Array, Array]:
    th, td, pd = merl.reference_grid()
    return merl.half_diff_to_directions(th, td, pd)


def ggx_table(
    alpha: float, f0: tuple[float, float, float], diffuse: tuple[float, float, float]
) -> Array:
    """A Lambertian + GGX microfacet BRDF tabulated at the bin reference angles.

    Entries whose reference directions fall below the horizon keep the values of the
    closed form evaluated with clamped cosines (the table is defined everywhere).
    """
    th, td, _ = merl.reference_grid()
    wi, wo = _grid_directions()
    ci = np.clip(wi[..., 2], 1e-3, None)
    co = np.clip(wo[..., 2], 1e-3, None)
    a2 = alpha * alpha
    d = a2 / (np.pi * (np.cos(th) ** 2 * (a2 - 1.0) + 1.0) ** 2)

    def g1(c: Array) -> Array:
        return 2.0 * c / (c + np.sqrt(a2 + (1.0 - a2) * c * c))

    f0a = np.asarray(f0)[:, None, None, None]
    fres = f0a + (1.0 - f0a) * (1.0 - np.cos(td)) ** 5
    spec = fres * d * g1(ci) * g1(co) / (4.0 * ci * co)
    return np.asarray(diffuse)[:, None, None, None] / np.pi + spec


def probe_table() -> Array:
    """A smooth table varying in all three coordinates, asymmetric in φd.

    Detects index-math mistakes (θh mapping, half-texel offset, φd sign or fold):
    ρ = 0.15 + 0.05·u_h + 0.04·cos(3θd)·(1 + sin 2φd) + 0.03·cos 2φd per channel, with
    channel-specific weights.
    """
    th, td, pd = merl.reference_grid()
    uh = np.sqrt(th / (np.pi / 2))
    base = 0.15 + 0.05 * uh + 0.04 * np.cos(3 * td) * (1 + np.sin(2 * pd)) + 0.03 * np.cos(2 * pd)
    return np.stack([base, 0.8 * base + 0.02 * np.sin(2 * pd), 1.2 * base], axis=0)
