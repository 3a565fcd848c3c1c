"""Compare two materials, attribute by attribute and with global BRDF metrics (paper Fig. 13).

Per-attribute similarity (Serrano et al. 2016, §7): the distance of materials A and B
for attribute k is ``|ŷ_k(A) − ŷ_k(B)|``, with ŷ the normalised attribute values
(:meth:`brdfedit.material.Material.attributes`); the attribute-space distance is the
Euclidean norm over the 14 of them (or over a chosen subset in :func:`similar`).

For contrast, the global metrics of Fores, Ferwerda and Gu (2012), computed over the
valid entries e (the control space's entries, both cosines > 0, measured by both
materials), per channel c and then averaged over the three channels (DESIGN §8):

- RMSE:                 ``sqrt( Σ_e (ρA − ρB)² / N )``
- cosine-weighted RMSE: ``sqrt( Σ_e w (ρA − ρB)² / Σ_e w )``
- cube-root metric:     ``sqrt( Σ_e w (∛ρA − ∛ρB)² / Σ_e w )``

with ρ the physical BRDF values (sr⁻¹) at the bin reference angles and
``w = cosθi·cosθo`` the space's reference cosines (:func:`brdfedit.merl.cosine_weights`).
The colour difference is CIE ΔE2000 (colour-science) between the CIELab colours of the
two albedos (:meth:`Material.colour`).

:func:`similar` ranks candidates (the 100 presets, or the ``.binary`` files of a folder)
by attribute-space distance. The presets' coordinates are cached in the user cache
keyed by the space's key, so a query does not re-tabulate 100 materials.
"""

from __future__ import annotations

import logging
import os
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from . import merl
from .colours import delta_e2000
from .constants import N_COMPONENTS
from .errors import BrdfEditError, InputError
from .functionals import ATTRIBUTES
from .material import Material
from .space import Space, load_space

__all__ = [
    "Comparison",
    "attribute_vector",
    "attributes_at",
    "compare",
    "folder_coordinates",
    "global_metrics",
    "material_entries",
    "parse_attributes",
    "preset_coordinates",
    "similar",
]

_LOG = logging.getLogger(__name__)

#: Default number of results of :func:`similar`.
DEFAULT_TOP = 5


@dataclass(frozen=True)
class Comparison:
    """Distances between two materials A and B.

    Attributes
    ----------
    name_a, name_b
        Display names.
    attributes_a, attributes_b
        Normalised attribute values (≈ [0, 1] in the MERL hull).
    attribute_distance
        Attribute → ``|ŷ_k(A) − ŷ_k(B)|`` (normalised units, ≥ 0).
    attribute_space_distance
        Euclidean norm of the 14 differences (normalised units).
    rmse, cosine_weighted_rmse, cube_root
        The global metrics of the module docstring: sr⁻¹ for the first two, sr^(−1/3)
        for the cube-root one; per channel then averaged.
    per_channel
        Metric → its three per-channel values (R, G, B).
    delta_e2000
        CIE ΔE2000 of the albedo colours; NaN where it is undefined (albedos so large
        that the formula overflows: :meth:`to_dict` gives ``None`` and says why).
    colour_a, colour_b
        CIELab (D65) of the albedos.
    n_entries
        Number of entries the global metrics use.
    """

    name_a: str
    name_b: str
    attributes_a: dict[str, float]
    attributes_b: dict[str, float]
    attribute_distance: dict[str, float]
    attribute_space_distance: float
    rmse: float
    cosine_weighted_rmse: float
    cube_root: float
    delta_e2000: float
    colour_a: tuple[float, float, float]
    colour_b: tuple[float, float, float]
    n_entries: int
    per_channel: dict[str, list[float]] = field(default_factory=dict)

    def _peak_l(self) -> float:
        return max(abs(self.colour_a[0]), abs(self.colour_b[0]))

    def to_dict(self) -> dict[str, Any]:
        """Plain data (for JSON), with the exact metric forms stated."""
        return {
            "a": self.name_a,
            "b": self.name_b,
            "attributes_a": dict(self.attributes_a),
            "attributes_b": dict(self.attributes_b),
            "attribute_distance": dict(self.attribute_distance),
            "attribute_space_distance": self.attribute_space_distance,
            "rmse": self.rmse,
            "cosine_weighted_rmse": self.cosine_weighted_rmse,
            "cube_root": self.cube_root,
            "per_channel": {k: list(v) for k, v in self.per_channel.items()},
            "delta_e2000": self.delta_e2000 if np.isfinite(self.delta_e2000) else None,
            **(
                {}
                if np.isfinite(self.delta_e2000)
                else {"delta_e2000_undefined": _DELTA_E_UNDEFINED.format(self._peak_l())}
            ),
            "colour_a_lab": list(self.colour_a),
            "colour_b_lab": list(self.colour_b),
            "n_entries": self.n_entries,
            "metric_forms": {
                "rmse": "mean_c sqrt(sum_e (rhoA-rhoB)^2 / N)",
                "cosine_weighted_rmse": "mean_c sqrt(sum_e w (rhoA-rhoB)^2 / sum_e w)",
                "cube_root": "mean_c sqrt(sum_e w (cbrt rhoA - cbrt rhoB)^2 / sum_e w)",
                "weights": "w = cos(theta_i) cos(theta_o) at the bin reference angles",
                "entries": "the space's entries (both cosines > 0) measured by both",
                "delta_e2000": "CIE 2000 between the CIELab (D65) colours of the albedos",
            },
        }


# ------------------------------------------------------------------------ metrics

#: Why ``delta_e2000`` is null in a report (formatted with the larger |L*|).
_DELTA_E_UNDEFINED = (
    "the albedo colours are far outside CIELab's range (L* up to {:.3g}): "
    "the CIE 2000 formula overflows"
)


def _rms(diff: npt.NDArray[np.float64], w: npt.NDArray[np.float64] | None = None) -> list[float]:
    """Per-row root mean square of ``diff``, weighted by ``w`` (None: equal weights;
    weights summing to 0 give NaN).

    Each row is scaled by its largest magnitude first, so values up to the float64 limit
    (a table of 1e300s) give their finite RMS instead of overflowing in the square.
    """
    scale = np.max(np.abs(diff), axis=1) if diff.size else np.zeros(diff.shape[0])
    unit = diff / np.where(scale > 0, scale, 1.0)[:, None]
    square = unit**2
    mean = square.mean(axis=1) if w is None else square @ w / float(w.sum())
    return [float(v) for v in scale * np.sqrt(mean)]


def global_metrics(
    rho_a: npt.ArrayLike,
    rho_b: npt.ArrayLike,
    weights: npt.ArrayLike,
    valid: npt.ArrayLike | None = None,
) -> dict[str, list[float]]:
    """RMSE, cosine-weighted RMSE and the cube-root metric, per channel.

    Parameters
    ----------
    rho_a, rho_b
        Physical BRDF values, shape (3, n) (sr⁻¹, ≥ 0 where valid).
    weights
        ``cosθi·cosθo`` per entry, shape (n,), > 0 where valid.
    valid
        Entries to use, shape (n,) (default: all).

    Returns
    -------
    dict
        ``{"rmse": [R, G, B], "cosine_weighted_rmse": [...], "cube_root": [...]}``.

    Raises
    ------
    InputError
        If the shapes disagree or no entry is valid.
    """
    a = np.asarray(rho_a, dtype=np.float64)
    b = np.asarray(rho_b, dtype=np.float64)
    w = np.asarray(weights, dtype=np.float64)
    if a.shape != b.shape or a.ndim != 2 or w.shape != a.shape[1:]:
        raise InputError(
            f"tables must be (c, n) with weights (n,), got {a.shape}, {b.shape}, {w.shape}"
        )
    keep = np.ones(w.shape, dtype=bool) if valid is None else np.asarray(valid, dtype=bool)
    if not np.any(keep):
        raise InputError("no entry is valid in both materials: nothing to compare")
    a, b, w = a[:, keep], b[:, keep], w[keep]
    diff = a - b
    cube = np.cbrt(np.maximum(a, 0.0)) - np.cbrt(np.maximum(b, 0.0))
    return {
        "rmse": _rms(diff),
        "cosine_weighted_rmse": _rms(diff, w),
        "cube_root": _rms(cube, w),
    }


def material_entries(material: Material) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.bool_]]:
    """A material's current physical values on the space's entries and which are measured.

    Returns
    -------
    rho, valid
        Shape (3, n) float64 and (n,) bool; an unedited material gives its source's
        values exactly.
    """
    rho = material.space.reconstruct_entries(
        material.lab, material.projection, material.residual_weight
    )
    return rho, material.projection.valid


def attribute_vector(material: Material) -> npt.NDArray[np.float64]:
    """The 14 normalised attribute values of a material's current state, in ATTRIBUTES order."""
    values = material.attributes()
    return np.array([values[k] for k in ATTRIBUTES], dtype=np.float64)


def attributes_at(x: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """Normalised attributes at points x = L/100, shape (..., 5) → (..., 14)."""
    from . import functionals, hull

    raw = functionals.load_released().evaluate(np.asarray(x, dtype=np.float64))
    return np.asarray(hull.load_normalisation().normalise(raw), dtype=np.float64)


def compare(a: Material, b: Material) -> Comparison:
    """Compare two materials (their current states).

    Raises
    ------
    InputError
        If the materials use different spaces or share no measured entry.
    """
    if a.space is not b.space and a.space.key != b.space.key:
        raise InputError("the two materials were opened in different control spaces")
    attr_a, attr_b = a.attributes(), b.attributes()
    distance = {k: abs(attr_a[k] - attr_b[k]) for k in ATTRIBUTES}
    space_distance = float(np.sqrt(sum(d * d for d in distance.values())))
    rho_a, valid_a = material_entries(a)
    rho_b, valid_b = material_entries(b)
    valid = valid_a & valid_b
    per_channel = global_metrics(rho_a, rho_b, a.space.weights, valid)
    lab_a, lab_b = a.colour(), b.colour()
    # Huge albedos (L* ~ 1e100) overflow inside the CIE 2000 formula: NaN, said in to_dict.
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        delta_e = float(delta_e2000(lab_a, lab_b))
    if not np.isfinite(delta_e):
        _LOG.info("ΔE2000 undefined for %s vs %s: %s, %s", a.name, b.name, lab_a, lab_b)
        delta_e = float("nan")
    return Comparison(
        name_a=a.name,
        name_b=b.name,
        attributes_a=attr_a,
        attributes_b=attr_b,
        attribute_distance=distance,
        attribute_space_distance=space_distance,
        rmse=float(np.mean(per_channel["rmse"])),
        cosine_weighted_rmse=float(np.mean(per_channel["cosine_weighted_rmse"])),
        cube_root=float(np.mean(per_channel["cube_root"])),
        delta_e2000=delta_e,
        colour_a=(float(lab_a[0]), float(lab_a[1]), float(lab_a[2])),
        colour_b=(float(lab_b[0]), float(lab_b[1]), float(lab_b[2])),
        n_entries=int(np.count_nonzero(valid)),
        per_channel=per_channel,
    )


# ------------------------------------------------------------------------ similar


def parse_attributes(names: Iterable[str] | None) -> list[str]:
    """Validate attribute keys (``None`` or empty → all 14, in ATTRIBUTES order).

    Raises
    ------
    InputError
        For an unknown or repeated key.
    """
    if names is None:
        return list(ATTRIBUTES)
    chosen: list[str] = []
    for name in names:
        key = name.strip()
        if key not in ATTRIBUTES:
            raise InputError(f"unknown attribute {key!r} (known: {', '.join(ATTRIBUTES)})")
        if key in chosen:
            raise InputError(f"attribute {key!r} given twice")
        chosen.append(key)
    return chosen or list(ATTRIBUTES)


def preset_coordinates(
    progress: Callable[[float], None] | None = None,
) -> dict[str, npt.NDArray[np.float64]]:
    """(L, a, b) coordinates (5, 3) of every preset, as :meth:`Material.open` projects them.

    These are the MERL hull's own points (:func:`brdfedit.hull.merl_lab_coordinates`),
    projected once with the loaded space and cached in the user cache; the attribute
    values follow from them with the functionals (:func:`attributes_at`), which is
    cheap. ``progress`` is told when the coordinates are ready.
    """
    from .hull import merl_lab_coordinates

    names, lab = merl_lab_coordinates()
    if progress is not None:
        progress(1.0)
    return {name: lab[i] for i, name in enumerate(names)}


def folder_coordinates(
    folder: str | os.PathLike[str], space: Space | None = None
) -> tuple[dict[str, npt.NDArray[np.float64]], dict[str, str]]:
    """Coordinates of the ``.binary`` files of a folder (not recursive).

    Returns
    -------
    coords, skipped
        File stem → (5, 3) coordinates; file name → why it was skipped (a malformed
        file is reported, not fatal).

    Raises
    ------
    InputError
        If the folder does not exist or holds no readable ``.binary`` file.
    """
    space = space or load_space()
    root = Path(folder)
    if not root.is_dir():
        raise InputError(f"{root}: not a folder")
    coords: dict[str, npt.NDArray[np.float64]] = {}
    skipped: dict[str, str] = {}
    for path in sorted(root.glob("*.binary")):
        try:
            coords[path.stem] = space.project(merl.read(path)).lab
        except BrdfEditError as exc:
            _LOG.warning("similar: skipping %s: %s", path, exc)
            skipped[path.name] = str(exc)
    if not coords:
        raise InputError(f"{root}: no readable .binary file")
    return coords, skipped


def similar(
    a: Material,
    candidates: Mapping[str, npt.ArrayLike] | None = None,
    by: Sequence[str] | None = None,
    top: int = DEFAULT_TOP,
    include_self: bool = False,
) -> list[tuple[str, float]]:
    """The candidates nearest to ``a`` in attribute space.

    Parameters
    ----------
    a
        The material (its current state).
    candidates
        Name → (L, a, b) coordinates (5, 3) or x = L/100 (5,); default the 100 presets
        (:func:`preset_coordinates`). A folder's files: :func:`folder_coordinates`.
    by
        Attribute keys to compare on (default all 14).
    top
        Number of results (≥ 1).
    include_self
        Keep the candidate named as ``a`` (``a.name``: the preset, or the file's stem
        among a folder's files). Left out by default: a material is trivially nearest
        to itself, at 0, and that answer says nothing.

    Returns
    -------
    list of (name, distance)
        Nearest first; distance is the Euclidean norm of the differences of the chosen
        normalised attributes. With ``include_self``, ``a`` itself, if among the
        candidates, comes first at 0.
    """
    if isinstance(top, bool) or not isinstance(top, (int, np.integer)) or top < 1:
        raise InputError(f"top must be an integer >= 1, got {top!r}")
    keys = parse_attributes(by)
    columns = [ATTRIBUTES.index(k) for k in keys]
    pool = preset_coordinates() if candidates is None else candidates
    if not pool:
        raise InputError("no candidates to compare with")
    names = [n for n in pool if include_self or n != a.name]
    if not names:
        raise InputError(f"no candidates to compare with besides {a.name} itself")
    xs = []
    for name in names:
        c = np.asarray(pool[name], dtype=np.float64)
        xs.append(c[:, 0] / 100.0 if c.shape == (N_COMPONENTS, 3) else c.reshape(N_COMPONENTS))
    values = attributes_at(np.stack(xs))[:, columns]
    # The same evaluation path as the candidates', so a candidate equal to ``a`` is at 0.
    mine = attributes_at(a.x)[columns]
    dist = np.sqrt(np.sum((values - mine) ** 2, axis=1))
    # Stable sort: equal distances keep the candidates' order.
    order = np.argsort(dist, kind="stable")[: int(top)]
    return [(names[i], float(dist[i])) for i in order]
