"""The BRDF table on the GPU: validity, filling, upload, and a sampling lobe fit.

The table (3, 90, 90, 180) of physical values becomes a float32 RGBA 3D texture of
width 180 (φd, fastest), height 90 (θd) and depth 90 (θh), channels interleaved (A
unused: Mesa's llvmpipe filters four-channel float textures about 1.5× faster than
three-channel ones).
Unmeasured entries (negative, non-finite, or outside a given mask) are replaced by
their nearest valid neighbour before upload, so that trilinear filtering never mixes
a marker value into reflectance; the shader still clamps the result at 0.

Sampling: :func:`fit_lobe` fits, per material, a GGX half-vector lobe (roughness α)
and the probability of sampling it rather than a cosine lobe. Any fit is unbiased
under the renderer's multiple importance sampling; a good one only lowers noise.
"""

from __future__ import annotations

import hashlib
import logging
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from .. import merl
from ..errors import InputError

__all__ = [
    "LOBE_THETA_D_BINS",
    "MAX_RENDER_VALUE",
    "BrdfTexture",
    "LobeFit",
    "fill_invalid",
    "fit_lobe",
    "fit_lobe_profile",
    "prepare_table",
    "validity_mask",
]

_TABLE_SHAPE = (3, *merl.SHAPE)
#: θd bins (from 0) averaged into the profile the sampling lobe is fitted to.
LOBE_THETA_D_BINS = 10

#: Largest BRDF value (sr⁻¹), light intensity or environment radiance the renderer
#: takes: products of two such values, divided by sampling densities, stay far inside
#: float32 (3.4e38), so a picture never overflows to Inf (or black). Larger BRDF values
#: are clamped for display; lights and environments beyond it are refused.
MAX_RENDER_VALUE = 1e12
#: Peaks clamped so far in this process (the warning is given for the first only).
_CLAMP_SAID: list[float] = []

log = logging.getLogger(__name__)


def validity_mask(
    rgb: npt.NDArray[Any], valid: npt.ArrayLike | None = None
) -> npt.NDArray[np.bool_] | None:
    """Entries usable as reflectance, or ``None`` when all are.

    Parameters
    ----------
    rgb
        Table of shape (3, 90, 90, 180).
    valid
        Optional mask (90, 90, 180) of entries the caller declares measured.

    Returns
    -------
    ndarray of bool or None
        False where ``valid`` is False or any channel is negative or not finite.
    """
    mask: npt.NDArray[np.bool_] | None = None
    if valid is not None:
        given = np.asarray(valid, dtype=bool)
        if given.shape != merl.SHAPE:
            raise InputError(f"valid mask must have shape {merl.SHAPE}, found {given.shape}")
        if not given.all():
            mask = given
    # Cheap screening first: min() propagates NaN, max() catches +inf.
    lo, hi = float(rgb.min()), float(rgb.max())
    if not (np.isfinite(lo) and np.isfinite(hi) and lo >= 0.0):
        usable = np.all(np.isfinite(rgb), axis=0) & np.all(rgb >= 0.0, axis=0)
        mask = usable if mask is None else (mask & usable)
    return mask


_fill_cache: dict[bytes, tuple[npt.NDArray[np.intp], npt.NDArray[np.intp]]] = {}


def _fill_indices(
    mask: npt.NDArray[np.bool_],
) -> tuple[npt.NDArray[np.intp], npt.NDArray[np.intp]]:
    """Flat indices of the invalid entries and of their nearest valid entries.

    Distances are Euclidean in bin units, with φd wrapping around (φd = 0 ≡ π).
    Cached per mask, so re-uploading tables with the same holes costs one gather.
    """
    key = hashlib.blake2b(np.packbits(mask).tobytes(), digest_size=16).digest()
    cached = _fill_cache.get(key)
    if cached is not None:
        return cached
    from scipy import ndimage  # lazily: only tables with holes need it

    n_p = merl.N_PHI_D
    pad = n_p // 2
    # Tile φd so that distances wrap across φd = 0 ≡ π.
    wrapped = np.concatenate([mask[..., -pad:], mask, mask[..., :pad]], axis=2)
    _, idx = ndimage.distance_transform_edt(~wrapped, return_indices=True)
    ih = idx[0][..., pad : pad + n_p]
    id_ = idx[1][..., pad : pad + n_p]
    ip = (idx[2][..., pad : pad + n_p] - pad) % n_p
    nearest = ((ih * merl.N_THETA_D + id_) * n_p + ip).astype(np.intp).ravel()
    holes = np.flatnonzero(~mask.ravel())
    result = (holes, nearest[holes])
    if len(_fill_cache) > 8:
        _fill_cache.clear()
    _fill_cache[key] = result
    return result


def fill_invalid(rgb: npt.NDArray[Any], mask: npt.NDArray[np.bool_]) -> npt.NDArray[np.float32]:
    """Replace invalid entries by their nearest valid neighbour.

    Parameters
    ----------
    rgb
        Table of shape (3, 90, 90, 180).
    mask
        True where entries are valid, shape (90, 90, 180); at least one must be.

    Returns
    -------
    ndarray of float32
        New table (3, 90, 90, 180) with every entry finite and ≥ 0.
    """
    if not mask.any():
        raise InputError("BRDF table has no valid (measured, non-negative) entry")
    holes, sources = _fill_indices(mask)
    out = np.array(rgb, dtype=np.float32).reshape(3, -1)
    out[:, holes] = out[:, sources]
    np.maximum(out, 0.0, out=out)
    return out.reshape(_TABLE_SHAPE)


def prepare_table(
    rgb: npt.ArrayLike | merl.MerlBRDF, valid: npt.ArrayLike | None = None
) -> npt.NDArray[np.float32]:
    """The texture data for a table: filled, float32, channels last.

    Parameters
    ----------
    rgb
        Physical table (3, 90, 90, 180) or a :class:`brdfedit.merl.MerlBRDF`.
    valid
        Optional mask of measured entries (90, 90, 180).

    Returns
    -------
    ndarray of float32
        Shape (90, 90, 180, 4) = (θh, θd, φd, RGB + 1), C-contiguous, all finite ≥ 0.
    """
    table: npt.NDArray[Any]
    if isinstance(rgb, merl.MerlBRDF):
        if valid is None:
            valid = rgb.valid
        table = rgb.rgb
    else:
        table = np.asarray(rgb)
    if table.shape != _TABLE_SHAPE:
        raise InputError(f"BRDF table must have shape {_TABLE_SHAPE}, found {table.shape}")
    mask = validity_mask(table, valid)
    if mask is not None:
        table = fill_invalid(table, mask)
    peak = float(np.max(table))
    if peak > MAX_RENDER_VALUE:
        # A float32 texture would hold Inf (and the picture turn black): clamp, say so,
        # once per process (every frame of a strip said it again: one line three times).
        level = logging.INFO if _CLAMP_SAID else logging.WARNING
        _CLAMP_SAID.append(peak)
        log.log(level, "BRDF values up to %.3g clamped to %.3g for display", peak, MAX_RENDER_VALUE)
    out = np.empty((*merl.SHAPE, 4), dtype=np.float32)
    for c in range(3):
        out[..., c] = np.minimum(table[c], MAX_RENDER_VALUE)
    out[..., 3] = 1.0
    return out


@dataclass(frozen=True)
class LobeFit:
    """A sampling lobe for one material.

    Attributes
    ----------
    alpha
        GGX roughness of the specular lobe, in [1e-3, 1].
    specular_probability
        Probability of sampling the GGX lobe rather than the cosine lobe, in [0.1, 0.9].
    """

    alpha: float
    specular_probability: float


def fit_lobe(texture_data: npt.NDArray[np.float32]) -> LobeFit:
    """Fit a cosine + GGX sampling mixture to a prepared table.

    The profile g(θh) is the channel-mean BRDF over the first 10° of θd (all φd).
    The diffuse level is its minimum beyond θh = 30°; the excess over it is matched
    in log space to the GGX shape D(θh)/D(0) over a grid of roughness values; the
    lobe's albedo ≈ 4πα²·excess(0) against the diffuse albedo π·level decides how
    often each lobe is sampled.

    Parameters
    ----------
    texture_data
        Output of :func:`prepare_table`, shape (90, 90, 180, 4).
    """
    g = texture_data[:, :LOBE_THETA_D_BINS, :, :3].mean(axis=(1, 2, 3)).astype(np.float64)
    return fit_lobe_profile(g)


def fit_lobe_profile(profile: npt.ArrayLike) -> LobeFit:
    """:func:`fit_lobe` from its profile g(θh), shape (90,): the channel-mean BRDF over
    the first :data:`LOBE_THETA_D_BINS` θd bins (all φd), sr⁻¹ (e.g. computed on the GPU)."""
    g = np.asarray(profile, dtype=np.float64)
    if g.shape != (merl.N_THETA_H,):
        raise InputError(f"lobe profile must have shape ({merl.N_THETA_H},), found {g.shape}")
    theta_h, _, _ = merl.bin_reference_angles()
    far = theta_h > np.radians(30.0)
    level = max(float(np.min(g[far])), 0.0)
    excess = np.maximum(g - level, 0.0)
    peak = float(excess[0])
    if not np.isfinite(peak) or peak <= 0.05 * max(level, 1e-12):
        return LobeFit(alpha=1.0, specular_probability=0.1)
    use = excess > 1e-3 * peak
    cos2 = np.cos(theta_h[use]) ** 2
    target = np.log(excess[use] / peak)
    alphas = np.geomspace(1e-3, 1.0, 120)
    a2 = alphas[:, None] ** 2
    shape = 2.0 * np.log(a2) - 2.0 * np.log(cos2[None, :] * (a2 - 1.0) + 1.0)
    err = np.sum((shape - target[None, :]) ** 2, axis=1)
    alpha = float(alphas[int(np.argmin(err))])
    spec_albedo = min(4.0 * np.pi * alpha**2 * peak, 1.0)
    diff_albedo = np.pi * level
    prob = spec_albedo / max(spec_albedo + diff_albedo, 1e-12)
    return LobeFit(alpha=alpha, specular_probability=float(np.clip(prob, 0.1, 0.9)))


class BrdfTexture:
    """A BRDF table as a float32 RGBA 3D texture with the MERL wrap modes.

    Filtering is trilinear; φd (x) repeats, θd (y) and θh (z) clamp to the edge.

    Parameters
    ----------
    ctx
        A moderngl context.
    """

    def __init__(self, ctx: Any) -> None:
        import moderngl

        self.ctx = ctx
        self.texture = ctx.texture3d((merl.N_PHI_D, merl.N_THETA_D, merl.N_THETA_H), 4, dtype="f4")
        self.texture.filter = (moderngl.LINEAR, moderngl.LINEAR)
        self.texture.repeat_x = True
        self.texture.repeat_y = False
        self.texture.repeat_z = False
        self.lobe = LobeFit(alpha=1.0, specular_probability=0.1)

    def update(
        self, rgb: npt.ArrayLike | merl.MerlBRDF, valid: npt.ArrayLike | None = None
    ) -> None:
        """Prepare and upload a new table (see :func:`prepare_table`) and refit the lobe."""
        data = prepare_table(rgb, valid)
        self.texture.write(data)
        self.lobe = fit_lobe(data)

    def update_prepared(self, data: npt.NDArray[np.float32]) -> None:
        """Upload texture data that is already prepared (finite, ≥ 0, (90, 90, 180, 4)
        float32, e.g. :meth:`brdfedit.space.FastReconstructor.table_rgba`) and refit
        the lobe, skipping :func:`prepare_table`."""
        if data.shape != (*merl.SHAPE, 4) or data.dtype != np.float32:
            raise InputError(f"texture data must be float32 {(*merl.SHAPE, 4)}, found {data.shape}")
        self.texture.write(data)
        self.lobe = fit_lobe(data)

    def use(self, location: int) -> None:
        """Bind to a texture unit."""
        self.texture.use(location=location)

    def release(self) -> None:
        """Free the GPU memory."""
        self.texture.release()
