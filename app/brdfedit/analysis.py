"""The paper's analysis of the attributes (Serrano et al. 2016, §6, Figs. 7–9), headless.

Fig. 8 — correlation between attributes (:func:`correlation`)
    Pearson's r with its two-sided p-value (``scipy.stats.pearsonr``) for every pair of
    the 14 attributes, and Spearman's ρ (``scipy.stats.spearmanr``). Shading classes as
    in the paper: ``"none"`` (grey) when p > 0.05, else ``"positive"``/``"negative"``
    with strength 1 (|r| ≤ 0.7), 2 (0.7 < |r| ≤ 0.8) or 3 (|r| > 0.8). Two populations:

    - ``"mos"``: the mean opinion scores of the 346 rated stimuli (the raw survey
      processed as the authors did, :func:`brdfedit.survey.compute_mos`) — the study's
      own data, which we read the paper's Fig. 8 to use;
    - ``"functionals"``: the released functionals' normalised values at the 400
      materials' published coordinates (``projections_Lab``).

Fig. 7 — mean score and agreement per cluster (:func:`cluster_agreement`)
    The MERL stimuli are grouped by Matusik's naming into six clusters (fabric,
    metallic, acrylic, plastic, phenolic, metallic-paint; :data:`CLUSTER_RULES`). Per
    material and attribute: the *mean score* is its MOS, the *agreement* the variance
    (population) of its ratings on the MOS scale ``(rating − 1)/4`` — the ratings that
    enter the MOS, i.e. from questionnaires passing the control test, outliers outside
    ``[Q1 − 1.5 IQR, Q3 + 1.5 IQR]`` removed. Per cluster and attribute: box-plot
    figures (min, Q1, median, Q3, max, mean) over the cluster's materials. Population:
    the rated MERL stimuli among the 346.

Fig. 9 — α1–α2 slices (:func:`slices`)
    Normalised functional values on a grid over x1 = L1/100 and x2 = L2/100 (spanning
    the 400 materials' coordinates), with x3..x5 held at a low and at a high value
    (the 10th and 90th percentiles of the 400 materials' coordinates). Population: the
    functionals evaluated on a grid; the 400 materials set its ranges.

Plots (:func:`plot_correlation`, :func:`plot_clusters`, :func:`plot_slices`) need
matplotlib (``pip install brdfedit[plots]``).
"""

from __future__ import annotations

import logging
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from . import fileio
from .constants import N_COMPONENTS
from .errors import InputError
from .functionals import ATTRIBUTES, DISPLAY_NAMES

__all__ = [
    "CLUSTERS",
    "CLUSTER_RULES",
    "DEFAULT_SLICE_ATTRIBUTES",
    "PLOT_DPI",
    "P_THRESHOLD",
    "STRENGTH_LIMITS",
    "ClusterStats",
    "Correlation",
    "Slices",
    "cluster_agreement",
    "cluster_of",
    "correlation",
    "figure_clusters",
    "figure_correlation",
    "figure_slices",
    "functional_population",
    "mos_population",
    "plot_clusters",
    "plot_correlation",
    "plot_slices",
    "png_writer",
    "shading_class",
    "slices",
]

_LOG = logging.getLogger(__name__)

#: No significant correlation above this p-value (paper Fig. 8: grey).
P_THRESHOLD = 0.05
#: |r| limits between the three strengths of the paper's shading.
STRENGTH_LIMITS = (0.7, 0.8)
#: The paper's six clusters of measured materials (§6.2), in its order.
CLUSTERS: tuple[str, ...] = (
    "fabric",
    "metallic",
    "acrylic",
    "plastic",
    "phenolic",
    "metallic-paint",
)
#: Name rules, first match wins: cluster → substrings of the MERL name, or exact names.
CLUSTER_RULES: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("metallic-paint", ("metallic-paint",)),
    ("fabric", ("fabric", "felt")),
    ("acrylic", ("acrylic",)),
    ("phenolic", ("phenolic",)),
    ("plastic", ("plastic",)),
    (
        "metallic",
        (
            "alum-bronze",
            "aluminium",
            "brass",
            "chrome",
            "nickel",
            "ss440",
            "steel",
            "tungsten-carbide",
            "two-layer-gold",
            "two-layer-silver",
        ),
    ),
)
#: Attributes of the paper's Fig. 9.
DEFAULT_SLICE_ATTRIBUTES: tuple[str, ...] = ("metallic", "refstrng", "rubber")
#: Percentiles of the 400 materials' x3..x5 used as "low" and "high" in the slices.
_SLICE_PERCENTILES = (10.0, 90.0)
_MERL_SUFFIX = "_5PCs.png"


def _square(values: npt.ArrayLike) -> list[list[float]]:
    return [[float(v) for v in row] for row in np.asarray(values)]


def shading_class(r: float, p: float) -> tuple[str, int]:
    """The paper's Fig. 8 class of a coefficient: (``none|positive|negative``, strength 0–3)."""
    if not np.isfinite(p) or p > P_THRESHOLD:
        return "none", 0
    sign = "positive" if r > 0 else "negative"
    size = abs(r)
    strength = 3 if size > STRENGTH_LIMITS[1] else 2 if size > STRENGTH_LIMITS[0] else 1
    return sign, strength


# ----------------------------------------------------------------- populations


def mos_population() -> tuple[tuple[str, ...], npt.NDArray[np.float64]]:
    """The rated stimuli (names) and their MOS (n, 14), from the raw survey (346 stimuli)."""
    from . import survey

    mos = survey.compute_mos()
    return mos.names, np.asarray(mos.scores, dtype=np.float64)


def functional_population() -> tuple[tuple[str, ...], npt.NDArray[np.float64]]:
    """All 400 stimuli (names) and their inputs x = L/100 (400, 5), from ``projections_Lab``."""
    from . import config, survey

    names = survey._read_names(config.serrano_dir())
    return names, survey.stimulus_inputs(names)


# ------------------------------------------------------------------- Fig. 8


@dataclass(frozen=True)
class Correlation:
    """Fig. 8: correlations of the 14 attributes over one population.

    Attributes
    ----------
    population
        ``"mos"`` or ``"functionals"`` (see the module docstring).
    n
        Number of samples (materials).
    pearson, pearson_p
        (14, 14) Pearson's r and its p-values.
    spearman, spearman_p
        (14, 14) Spearman's ρ and its p-values.
    """

    population: str
    description: str
    n: int
    pearson: npt.NDArray[np.float64]
    pearson_p: npt.NDArray[np.float64]
    spearman: npt.NDArray[np.float64]
    spearman_p: npt.NDArray[np.float64]

    def classes(self) -> list[list[str]]:
        """Shading class per pair: ``"none"`` or ``"positive-1"`` … ``"negative-3"``."""
        out = []
        for i in range(len(ATTRIBUTES)):
            row = []
            for j in range(len(ATTRIBUTES)):
                sign, strength = shading_class(self.pearson[i, j], self.pearson_p[i, j])
                row.append(sign if strength == 0 else f"{sign}-{strength}")
            out.append(row)
        return out

    def same_trend(self) -> float:
        """Share of the 91 pairs where Spearman agrees with Pearson in sign and significance."""
        agree = total = 0
        for i in range(len(ATTRIBUTES)):
            for j in range(i + 1, len(ATTRIBUTES)):
                a = shading_class(self.pearson[i, j], self.pearson_p[i, j])[0]
                b = shading_class(self.spearman[i, j], self.spearman_p[i, j])[0]
                agree += int(a == b)
                total += 1
        return agree / total

    def to_dict(self) -> dict[str, Any]:
        """Plain data (for JSON)."""
        return {
            "population": self.population,
            "description": self.description,
            "n": self.n,
            "attributes": list(ATTRIBUTES),
            "pearson": _square(self.pearson),
            "pearson_p": _square(self.pearson_p),
            "classes": self.classes(),
            "spearman": _square(self.spearman),
            "spearman_p": _square(self.spearman_p),
            "spearman_same_trend": self.same_trend(),
            "shading": (
                f"none if p > {P_THRESHOLD}; strength 1 for |r| <= {STRENGTH_LIMITS[0]}, "
                f"2 for <= {STRENGTH_LIMITS[1]}, 3 above"
            ),
        }


def _pairwise(
    values: npt.NDArray[np.float64], method: str
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    from scipy import stats

    m = values.shape[1]
    r = np.eye(m)
    p = np.zeros((m, m))
    test = stats.pearsonr if method == "pearson" else stats.spearmanr
    for i in range(m):
        for j in range(i + 1, m):
            result = test(values[:, i], values[:, j])
            r[i, j] = r[j, i] = float(result.statistic)
            p[i, j] = p[j, i] = float(result.pvalue)
    return r, p


def correlation(population: str = "mos") -> Correlation:
    """Fig. 8 over ``"mos"`` (346 rated stimuli) or ``"functionals"`` (400 materials).

    Raises
    ------
    InputError
        For another population name.
    """
    if population == "mos":
        _, values = mos_population()
        description = "mean opinion scores of the rated stimuli (raw survey, authors' processing)"
    elif population == "functionals":
        from .compare import attributes_at

        _, x = functional_population()
        values = attributes_at(x)
        description = "released functionals' normalised values at the 400 materials' coordinates"
    else:
        raise InputError(f"unknown population {population!r} (choose mos or functionals)")
    r, p = _pairwise(values, "pearson")
    rho, p_s = _pairwise(values, "spearman")
    return Correlation(population, description, int(values.shape[0]), r, p, rho, p_s)


# ------------------------------------------------------------------- Fig. 7


def cluster_of(name: str) -> str | None:
    """The cluster of a MERL material name (file names ``…_5PCs.png`` accepted), or None."""
    stem = name[: -len(_MERL_SUFFIX)] if name.endswith(_MERL_SUFFIX) else name
    for cluster, patterns in CLUSTER_RULES:
        if any(pattern in stem for pattern in patterns):
            return cluster
    return None


@dataclass(frozen=True)
class ClusterStats:
    """Fig. 7 for one cluster.

    Attributes
    ----------
    cluster
        Its name.
    materials
        The cluster's rated MERL materials.
    mean_scores, agreement
        (n_materials, 14): MOS, and the variance of the ratings on the MOS scale.
    """

    cluster: str
    materials: tuple[str, ...]
    mean_scores: npt.NDArray[np.float64]
    agreement: npt.NDArray[np.float64]

    @staticmethod
    def _boxes(values: npt.NDArray[np.float64]) -> dict[str, dict[str, float]]:
        out = {}
        for j, key in enumerate(ATTRIBUTES):
            col = values[:, j]
            q1, med, q3 = np.percentile(col, [25, 50, 75])
            out[key] = {
                "min": float(col.min()),
                "q1": float(q1),
                "median": float(med),
                "q3": float(q3),
                "max": float(col.max()),
                "mean": float(col.mean()),
            }
        return out

    def to_dict(self) -> dict[str, Any]:
        """Plain data (for JSON)."""
        return {
            "cluster": self.cluster,
            "materials": list(self.materials),
            "mean_score": self._boxes(self.mean_scores),
            "agreement": self._boxes(self.agreement),
            "per_material": {
                name: {
                    "mean_score": [float(v) for v in self.mean_scores[i]],
                    "agreement": [float(v) for v in self.agreement[i]],
                }
                for i, name in enumerate(self.materials)
            },
        }


def _inlier_ratings() -> dict[str, npt.NDArray[np.float64]]:
    """Per kept stimulus, its ratings (k, 14) with the MOS's outlier rule applied (NaN)."""
    from . import survey

    mos = survey.compute_mos()
    kept = set(mos.names)
    pooled: dict[str, list[npt.NDArray[np.int64]]] = {}
    for q in survey.read_questionnaires():
        if not q.passes_control():
            continue
        for image, row in zip(q.images, q.ratings, strict=True):
            if image in kept:
                pooled.setdefault(image, []).append(row)
    out = {}
    for name, rows in pooled.items():
        r = np.array(rows, dtype=np.float64)
        q1 = np.percentile(r, 25, axis=0, method="hazen")
        q3 = np.percentile(r, 75, axis=0, method="hazen")
        iqr = q3 - q1
        inside = (r >= q1 - 1.5 * iqr) & (r <= q3 + 1.5 * iqr)
        out[name] = np.where(inside, (r - 1.0) / 4.0, np.nan)
    return out


def cluster_agreement(clusters: Sequence[str] | None = None) -> dict[str, ClusterStats]:
    """Fig. 7 for the chosen clusters (default all six).

    Raises
    ------
    InputError
        For an unknown cluster.
    """
    chosen = list(CLUSTERS) if not clusters else list(clusters)
    for cluster in chosen:
        if cluster not in CLUSTERS:
            raise InputError(f"unknown cluster {cluster!r} (choose from {', '.join(CLUSTERS)})")
    names, scores = mos_population()
    ratings = _inlier_ratings()
    out: dict[str, ClusterStats] = {}
    for cluster in chosen:
        rows = [
            i for i, n in enumerate(names) if n.endswith(_MERL_SUFFIX) and cluster_of(n) == cluster
        ]
        if not rows:
            _LOG.warning("cluster %s has no rated material", cluster)
            continue
        members = tuple(names[i][: -len(_MERL_SUFFIX)] for i in rows)
        agreement = np.stack([np.nanvar(ratings[names[i]], axis=0) for i in rows])
        out[cluster] = ClusterStats(cluster, members, scores[rows], agreement)
    return out


# ------------------------------------------------------------------- Fig. 9


@dataclass(frozen=True)
class Slices:
    """Fig. 9: attribute values on α1–α2 grids at low and high α3..α5.

    Attributes
    ----------
    attributes
        The attributes shown.
    x1, x2
        Grid axes (L1/100, L2/100), shapes (n1,) and (n2,).
    levels
        ``{"low": (x3, x4, x5), "high": (...)}``.
    values
        Attribute → level → (n2, n1) normalised values (rows along x2).
    """

    attributes: tuple[str, ...]
    x1: npt.NDArray[np.float64]
    x2: npt.NDArray[np.float64]
    levels: dict[str, tuple[float, float, float]]
    values: dict[str, dict[str, npt.NDArray[np.float64]]]

    def to_dict(self) -> dict[str, Any]:
        """Plain data (for JSON), values rounded to 4 decimals."""
        return {
            "population": "functionals on a grid; ranges from the 400 materials' coordinates",
            "attributes": list(self.attributes),
            "x1": [float(v) for v in self.x1],
            "x2": [float(v) for v in self.x2],
            "levels": {k: list(v) for k, v in self.levels.items()},
            "levels_rule": (
                f"x3..x5 at the {_SLICE_PERCENTILES[0]:g}th (low) and "
                f"{_SLICE_PERCENTILES[1]:g}th (high) percentiles of the 400 materials"
            ),
            "values": {
                a: {lvl: np.round(v, 4).tolist() for lvl, v in per.items()}
                for a, per in self.values.items()
            },
        }


def slices(attributes: Sequence[str] | None = None, resolution: int = 41) -> Slices:
    """Fig. 9 slices for ``attributes`` (default metallic, refstrng, rubber).

    Raises
    ------
    InputError
        Unknown attribute, or resolution outside 2..512.
    """
    from .compare import attributes_at  # the normalised attributes' one rule

    keys = tuple(attributes) if attributes else DEFAULT_SLICE_ATTRIBUTES
    for key in keys:
        if key not in ATTRIBUTES:
            raise InputError(f"unknown attribute {key!r} (known: {', '.join(ATTRIBUTES)})")
    if isinstance(resolution, bool) or not 2 <= int(resolution) <= 512:
        raise InputError(f"resolution must be within 2..512, got {resolution}")
    _, x = functional_population()
    x1 = np.linspace(x[:, 0].min(), x[:, 0].max(), int(resolution))
    x2 = np.linspace(x[:, 1].min(), x[:, 1].max(), int(resolution))
    low = np.percentile(x[:, 2:], _SLICE_PERCENTILES[0], axis=0)
    high = np.percentile(x[:, 2:], _SLICE_PERCENTILES[1], axis=0)
    levels = {"low": low, "high": high}
    g1, g2 = np.meshgrid(x1, x2)
    columns = [ATTRIBUTES.index(k) for k in keys]
    values: dict[str, dict[str, npt.NDArray[np.float64]]] = {k: {} for k in keys}
    for level, rest in levels.items():
        grid = np.concatenate(
            [g1[..., None], g2[..., None], np.broadcast_to(rest, (*g1.shape, 3))], axis=-1
        )
        v = attributes_at(grid.reshape(-1, N_COMPONENTS)).reshape(*g1.shape, -1)
        for key, col in zip(keys, columns, strict=True):
            values[key][level] = v[..., col]
    return Slices(
        keys,
        x1,
        x2,
        {k: (float(v[0]), float(v[1]), float(v[2])) for k, v in levels.items()},
        values,
    )


# -------------------------------------------------------------------- plots


def _pyplot() -> Any:
    try:
        import matplotlib
    except ImportError:
        raise InputError(
            "plots need matplotlib: install the plots extra (pip install 'brdfedit[plots]')"
        ) from None
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


#: Resolution of the PNG figures (dots per inch).
PLOT_DPI = 100


def png_writer(fig: Any) -> fileio.Writer:
    """A :mod:`brdfedit.fileio` writer that saves ``fig`` as PNG at :data:`PLOT_DPI`."""
    return lambda tmp: fig.savefig(tmp, format="png", dpi=PLOT_DPI)


def _save(fig: Any, path: Path) -> Path:
    # Atomic: a temporary file in the same folder, renamed into place.
    plt = _pyplot()
    try:
        fileio.write_file(path, png_writer(fig), True)
    finally:
        plt.close(fig)
    return path


#: Fig. 8 colours: grey; blue (positive) and orange (negative), light to dark.
_GREY = "#d0d0d0"
_BLUES = ("#c6dbef", "#6baed6", "#08519c")
_ORANGES = ("#fdd0a2", "#fd8d3c", "#d94801")


def figure_correlation(result: Correlation) -> Any:
    """Fig. 8 (shaded matrix with the coefficients) as a matplotlib figure, not saved."""
    plt = _pyplot()
    n = len(ATTRIBUTES)
    rgb = np.zeros((n, n, 3))
    from matplotlib.colors import to_rgb

    for i in range(n):
        for j in range(n):
            sign, strength = shading_class(result.pearson[i, j], result.pearson_p[i, j])
            colour = (
                _GREY
                if strength == 0
                else (_BLUES if sign == "positive" else _ORANGES)[strength - 1]
            )
            rgb[i, j] = to_rgb(colour)
    fig, ax = plt.subplots(figsize=(8.2, 7.2))
    ax.imshow(rgb, interpolation="nearest")
    labels = [DISPLAY_NAMES[k] for k in ATTRIBUTES]
    ax.set_xticks(range(n), labels, rotation=60, ha="right", fontsize=8)
    ax.set_yticks(range(n), labels, fontsize=8)
    for i in range(n):
        for j in range(n):
            r = result.pearson[i, j]
            dark = shading_class(r, result.pearson_p[i, j])[1] == 3
            ax.text(
                j, i, f"{r:.2f}", ha="center", va="center", fontsize=6.5,
                color="white" if dark else "black",
            )  # fmt: skip
    ax.set_title(
        f"Pearson correlation of the attributes ({result.population}, n = {result.n})\n"
        f"grey: p > {P_THRESHOLD}; blue +, orange −; shades split at |r| "
        f"{STRENGTH_LIMITS[0]} and {STRENGTH_LIMITS[1]}",
        fontsize=9,
    )
    fig.tight_layout()
    return fig


def plot_correlation(result: Correlation, path: str | os.PathLike[str]) -> Path:
    """Draw Fig. 8 (shaded matrix with the coefficients) to a PNG."""
    return _save(figure_correlation(result), Path(path))


def figure_clusters(stats: ClusterStats) -> Any:
    """Fig. 7 (box plots of mean scores and agreement over a cluster), not saved."""
    plt = _pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    labels = [DISPLAY_NAMES[k] for k in ATTRIBUTES]
    for ax, data, title in (
        (axes[0], stats.mean_scores, "mean score"),
        (axes[1], stats.agreement, "agreement (variance of ratings)"),
    ):
        ax.boxplot([data[:, j] for j in range(len(ATTRIBUTES))], whis=(0, 100))
        ax.set_xticks(range(1, len(labels) + 1), labels, rotation=60, ha="right", fontsize=8)
        ax.set_title(f"{stats.cluster} ({len(stats.materials)} materials): {title}", fontsize=9)
    axes[0].set_ylim(0, 1)
    axes[1].set_ylim(0, 0.25)
    fig.tight_layout()
    return fig


def plot_clusters(stats: ClusterStats, path: str | os.PathLike[str]) -> Path:
    """Draw Fig. 7 (box plots of mean scores and agreement over a cluster) to a PNG."""
    return _save(figure_clusters(stats), Path(path))


def figure_slices(result: Slices) -> Any:
    """Fig. 9 (one row per attribute, low and high α3..α5) as a figure, not saved."""
    plt = _pyplot()
    rows = len(result.attributes)
    fig, axes = plt.subplots(rows, 2, figsize=(7, 3.0 * rows), squeeze=False)
    extent = (result.x1[0], result.x1[-1], result.x2[0], result.x2[-1])
    for r, key in enumerate(result.attributes):
        for c, level in enumerate(("low", "high")):
            ax = axes[r][c]
            im = ax.imshow(
                result.values[key][level],
                origin="lower",
                extent=extent,
                aspect="auto",
                vmin=0.0,
                vmax=1.0,
                cmap="viridis",
            )
            rest = ", ".join(f"{v:.2f}" for v in result.levels[level])
            ax.set_title(f"{DISPLAY_NAMES[key]}, {level} x3..x5 = ({rest})", fontsize=8)
            ax.set_xlabel("x1 = L1/100", fontsize=8)
            ax.set_ylabel("x2 = L2/100", fontsize=8)
            fig.colorbar(im, ax=ax, fraction=0.046)
    fig.tight_layout()
    return fig


def plot_slices(result: Slices, path: str | os.PathLike[str]) -> Path:
    """Draw Fig. 9 (one row per attribute, low and high α3..α5) to a PNG."""
    return _save(figure_slices(result), Path(path))
