"""Perceptual attributes for analytic BRDFs (Serrano et al. 2016, §7 and Fig. 14).

1. **The batch of fits** (:func:`study_fits`): every preset (the 100 MERL materials, from
   their neural BRDFs) and every material of the study (400: the 94 MERL ones are
   presets; the 306 synthesised ones exist only as published coordinates ``L``, so
   their tables are *reconstructed from the space* with 5 components and a = b = 0,
   i.e. achromatic, as :meth:`brdfedit.space.Space.reconstruct_entries` does) is fitted
   to a model of :mod:`brdfedit.fit`. For speed the batch fits on
   :data:`BATCH_ENTRIES` entries (a fixed subsample) and reports each fit's error on
   :data:`EVAL_ENTRIES` other entries (another fixed subsample), so the error is not
   measured on the points fitted. The batch is cached.
2. **The functionals' inputs** (:func:`to_vector`): five numbers scaled to about
   [0, 1], like the PCA functionals' ``L / 100``:

   ====  ==============================================================
   x[0]  luminance of the diffuse albedo, Y(ρd)
   x[1]  (log10 Y(ks) + 3) / 4: the specular scale, log, 1e-3..10 → 0..1
   x[2]  (log10 α + 3) / 3: the roughness, log, 1e-3..1 → 0..1
   x[3]  F0
   x[4]  saturation of the specular colour, (max ks − min ks) / max ks
   ====  ==============================================================

   (Y = 0.2126 R + 0.7152 G + 0.0722 B.) Hue and chromaticity are not inputs, as a
   and b are not in the paper's functionals: an edit keeps the diffuse colour's
   chromaticity and the specular colour's hue (:func:`from_vector`).
3. **Functionals** (:func:`train`): the paper's recipe
   (:func:`brdfedit.functionals.fit_all`: 10 k-means centres, σ = 10) trained on those
   inputs of the 346 rated stimuli with the study's scores; :func:`cross_validate`
   gives the 10-fold CV MSE on the same folds as the PCA functionals'.
4. **Editing** (:class:`AnalyticEditor`): the 14 normalised sliders move x inside the
   convex hull of the 400 study materials' vectors, with the same solver as the PCA
   space (:class:`brdfedit.solver.Solver`, :class:`brdfedit.hull.Hull`).
5. **Fig. 14** (:func:`functional_slice`): a functional on a grid over (ks, α) with
   the other inputs of a material held.
"""

from __future__ import annotations

import hashlib
import inspect
import json
import logging
import math
import time
from collections.abc import Callable, Collection, Mapping, Sequence
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from . import config, fileio, fit, merl, nbrdf, strictjson, survey
from .colours import LUMINANCE
from .constants import LOCAL_NUDGE, N_COMPONENTS
from .errors import DatasetError, InputError
from .functionals import ATTRIBUTES, PAPER_RECIPE, RBFNetworks, fit_all

__all__ = [
    "BATCH_ENTRIES",
    "EVAL_ENTRIES",
    "INPUT_NAMES",
    "LUMINANCE",
    "AnalyticEdit",
    "AnalyticEditor",
    "StudyFit",
    "batch_report",
    "cross_validate",
    "editor",
    "fit_study_materials",
    "from_vector",
    "functional_slice",
    "hull_ranges",
    "slice_inputs",
    "stimulus_material",
    "study_fits",
    "to_vector",
    "train",
    "training_set",
]

_LOG = logging.getLogger(__name__)

#: Entries each batch fit uses (a fixed subsample; see ``benchmarks/bench_fit.py`` for
#: the check that it gives the parameters of a 20,000-entry fit).
BATCH_ENTRIES = 2500
#: Entries (another fixed subsample) the batch's errors are measured on.
EVAL_ENTRIES = 10000
_EVAL_SEED = 7
_BATCH_VERSION = "analytic-v1"
#: Names of the five inputs of the analytic functionals.
INPUT_NAMES: tuple[str, ...] = (
    "diffuse luminance",
    "log specular scale",
    "log roughness",
    "F0",
    "specular saturation",
)
_KS_LOG_MIN, _KS_LOG_SPAN = -3.0, 4.0
_ALPHA_LOG_MIN, _ALPHA_LOG_SPAN = -3.0, 3.0
_SYNTH_SUFFIX = ".png"
_MERL_SUFFIX = "_5PCs.png"


# ------------------------------------------------------------------ parameter vector


def to_vector(result: fit.FitResult) -> npt.NDArray[np.float64]:
    """The five functional inputs of a fit (see the module docstring), shape (5,)."""
    ks = np.asarray(result.specular)
    y_ks = max(float(LUMINANCE @ ks), 10.0**_KS_LOG_MIN)
    top = float(ks.max())
    saturation = (top - float(ks.min())) / top if top > 0 else 0.0
    return np.array(
        [
            float(LUMINANCE @ result.diffuse),
            (math.log10(y_ks) - _KS_LOG_MIN) / _KS_LOG_SPAN,
            (math.log10(result.roughness) - _ALPHA_LOG_MIN) / _ALPHA_LOG_SPAN,
            result.f0,
            saturation,
        ]
    )


def _hue_shape(colour: npt.NDArray[np.float64]) -> npt.NDArray[np.float64] | None:
    """(c − min)/(max − min) of a colour, or None for a grey one."""
    lo, hi = float(colour.min()), float(colour.max())
    if hi <= 0 or (hi - lo) <= 1e-9 * hi:
        return None
    return (colour - lo) / (hi - lo)


def from_vector(x: npt.ArrayLike, template: fit.FitResult) -> fit.FitResult:
    """Parameters with the inputs ``x`` (5,) and the colours of ``template``.

    The diffuse albedo keeps the template's chromaticity (ρd ∝ template ρd; grey if it
    is black) and the specular colour its hue: ks = m·(1 − s·(1 − u)) with u the
    template's (ks − min)/(max − min) (its diffuse's when its ks is grey; then a grey
    template stays grey), s the saturation x[4] and m set by the luminance. Values are
    clipped to the fit's bounds.
    """
    v = np.asarray(x, dtype=np.float64).reshape(N_COMPONENTS)
    y_d = max(float(v[0]), 0.0)
    base_d = np.asarray(template.diffuse)
    lum_d = float(LUMINANCE @ base_d)
    chroma = base_d / lum_d if lum_d > 0 else np.ones(3)
    diffuse = np.clip(y_d * chroma, 0.0, fit.DIFFUSE_MAX)
    y_s = 10.0 ** (_KS_LOG_MIN + _KS_LOG_SPAN * float(v[1]))
    shape = _hue_shape(np.asarray(template.specular))
    if shape is None:
        shape = _hue_shape(base_d)
    saturation = float(np.clip(v[4], 0.0, 1.0))
    colour = np.ones(3) if shape is None else 1.0 - saturation * (1.0 - shape)
    specular = np.clip(colour * y_s / float(LUMINANCE @ colour), 0.0, fit.SPECULAR_MAX)
    alpha = float(
        np.clip(
            10.0 ** (_ALPHA_LOG_MIN + _ALPHA_LOG_SPAN * float(v[2])), fit.ALPHA_MIN, fit.ALPHA_MAX
        )
    )
    return fit.FitResult(
        model=template.model,
        diffuse=diffuse,
        specular=specular,
        roughness=alpha,
        f0=float(np.clip(v[3], 0.0, 1.0)),
        source=template.source,
    )


# ------------------------------------------------------------------------ the batch


@dataclass(frozen=True, eq=False)
class StudyFit:
    """One material of the batch.

    Attributes
    ----------
    name
        Preset name (``"alum-bronze"``) or synthesised stimulus number (``"001"``).
    kind
        ``"preset"`` (a MERL material, from its neural BRDF) or ``"synthesized"``
        (reconstructed from its published coordinates).
    in_study
        Whether it is one of the 400 materials of the study.
    fit
        The fit (on :data:`BATCH_ENTRIES` entries).
    eval_error, eval_relative_error
        The loss and relative error on :data:`EVAL_ENTRIES` other entries.
    """

    name: str
    kind: str
    in_study: bool
    fit: fit.FitResult
    eval_error: float
    eval_relative_error: float

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        return {
            "name": self.name,
            "kind": self.kind,
            "in_study": self.in_study,
            "fit": self.fit.to_dict(),
            "eval_error": self.eval_error,
            "eval_relative_error": self.eval_relative_error,
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> StudyFit:
        """Inverse of :meth:`to_dict`."""
        return cls(
            name=str(data["name"]),
            kind=str(data["kind"]),
            in_study=bool(data["in_study"]),
            fit=fit.FitResult.from_dict(dict(data["fit"])),
            eval_error=strictjson.number_or_nan(data["eval_error"]),
            eval_relative_error=strictjson.number_or_nan(data["eval_relative_error"]),
        )


def _study_names() -> tuple[str, ...]:
    path = config.serrano_dir() / "names.txt"
    try:
        return tuple(line.strip() for line in path.read_text().splitlines() if line.strip())
    except OSError as exc:
        raise DatasetError(f"{path}: cannot read ({exc.strerror})") from None


def stimulus_material(image: str) -> tuple[str, str]:
    """(batch name, kind) of a study image: ``"alum-bronze_5PCs.png"`` → preset
    ``"alum-bronze"``; ``"001.png"`` → synthesised ``"001"``."""
    if image.endswith(_MERL_SUFFIX):
        return image[: -len(_MERL_SUFFIX)], "preset"
    if image.endswith(_SYNTH_SUFFIX):
        return image[: -len(_SYNTH_SUFFIX)], "synthesized"
    raise DatasetError(f"study image {image!r}: expected NNN.png or NAME_5PCs.png")


def _batch_key(model: str) -> str:
    # Hashing reads every dataset file: once per process and data folder (a report
    # asks for the same batch several times).
    return _batch_key_in(model, config.merl_nbrdf_dir(), config.serrano_dir())


@lru_cache(maxsize=8)
def _batch_key_in(model: str, nbrdf_dir: Path, serrano: Path) -> str:
    from .space import _hash_files, space_cache_key

    digest = hashlib.sha256(f"{_BATCH_VERSION}-{model}-{BATCH_ENTRIES}-{EVAL_ENTRIES}".encode())
    # The code that makes the batch (not the rest of this module, so that editing the
    # functionals or the editor does not refit 400 materials).
    for obj in (_compute_batch, stimulus_material, StudyFit, fit):
        digest.update(inspect.getsource(obj).encode())
    digest.update(space_cache_key().encode())  # hashes the neural BRDFs and MERL coordinates
    _hash_files(sorted((serrano / "projections_Lab").glob("*.mat")), digest)
    digest.update("\n".join(_study_names()).encode())
    return digest.hexdigest()[:20]


def _compute_batch(
    model: str,
    progress: Callable[[str, float], None] | None,
    only: Collection[str] | None = None,
) -> list[StudyFit]:
    from .space import load_space

    report = progress or (lambda stage, fraction: None)
    space = load_space()
    fit_idx = fit.sample_entries(BATCH_ENTRIES)
    eval_idx = fit.sample_entries(EVAL_ENTRIES, seed=_EVAL_SEED)
    both = np.union1d(fit_idx, eval_idx)
    pos_fit = np.searchsorted(both, fit_idx)
    pos_eval = np.searchsorted(both, eval_idx)
    geo_fit = fit.EntrySample.from_index(fit_idx)
    geo_eval = fit.EntrySample.from_index(eval_idx)
    grid_mask = np.zeros(merl.N_ENTRIES, dtype=bool)
    grid_mask[both] = True
    # Positions of the entries among the space's (its mask is the geometric mask).
    space_pos = np.searchsorted(np.flatnonzero(space.mask.reshape(-1)), both).astype(np.intp)
    study = _study_names()
    study_kinds = dict(stimulus_material(image) for image in study)
    jobs: list[tuple[str, str]] = [(name, "preset") for name in nbrdf.list_materials()]
    jobs += [(name, kind) for name, kind in study_kinds.items() if kind == "synthesized"]
    missing = [n for n, k in study_kinds.items() if k == "preset" and n not in dict(jobs)]
    if missing:
        raise DatasetError(f"study materials without a neural BRDF: {', '.join(missing[:3])}")
    if only is not None:
        unknown = sorted(set(only) - {name for name, _ in jobs})
        if unknown:
            raise InputError(f"not a preset or study material: {', '.join(unknown[:3])}")
        jobs = [job for job in jobs if job[0] in only]
    out: list[StudyFit] = []
    for i, (name, kind) in enumerate(jobs):
        if kind == "preset":
            rho = nbrdf.tabulate(name, grid_mask.reshape(merl.SHAPE)).astype(np.float64)
        else:
            lightness = survey.stimulus_inputs([f"{name}{_SYNTH_SUFFIX}"])[0] * 100.0
            lab = np.zeros((N_COMPONENTS, 3))
            lab[:, 0] = lightness
            rho = space.reconstruct_entries(lab, index=space_pos)
        rho = np.maximum(rho, 0.0)
        result = fit.fit_entries(rho[:, pos_fit], geo_fit, model, source=name)
        values = fit.model_values(
            model, geo_eval, result.diffuse, result.specular, result.roughness, result.f0
        )
        loss, rel = fit.loss_terms(values, rho[:, pos_eval], geo_eval.weights)
        out.append(StudyFit(name, kind, name in study_kinds, result, loss, rel))
        report(f"fitting {len(jobs)} materials ({model})", (i + 1) / len(jobs))
    return out


_BATCHES: dict[str, list[StudyFit]] = {}


def fit_study_materials(model: str, names: Collection[str]) -> list[StudyFit]:
    """Some materials of the batch, fitted exactly as :func:`study_fits` does (not cached).

    ``names`` are preset names or synthesised stimulus numbers (``"001"``).
    """
    if model not in fit.MODELS:
        raise InputError(f"unknown model {model!r} (known: {', '.join(fit.MODELS)})")
    return _compute_batch(model, None, set(names))


def study_fits(
    model: str = "ggx",
    use_cache: bool = True,
    progress: Callable[[str, float], None] | None = None,
) -> list[StudyFit]:
    """The batch: fits of the 100 presets and the 306 synthesised study materials.

    Cached in the user cache (``analytic-<model>-<key>.json``) under a key hashing the
    code, the settings, the space's key (the neural BRDFs) and the published
    coordinates. A first run takes a minute or two.
    """
    if model not in fit.MODELS:
        raise InputError(f"unknown model {model!r} (known: {', '.join(fit.MODELS)})")
    key = _batch_key(model)
    if use_cache and key in _BATCHES:
        return _BATCHES[key]
    path = config.cache_dir() / f"analytic-{model}-{key}.json"
    if use_cache and path.is_file():
        try:
            data = json.loads(path.read_text())
            fits = [StudyFit.from_dict(d) for d in data["fits"]]
            _BATCHES[key] = fits
            return fits
        except (OSError, ValueError, KeyError, InputError) as exc:
            _LOG.warning("recomputing damaged analytic batch %s: %s", path, exc)
    t0 = time.perf_counter()
    fits = _compute_batch(model, progress)
    _LOG.info("analytic batch (%s): %d fits in %.1f s", model, len(fits), time.perf_counter() - t0)
    if use_cache:
        fileio.write_text(
            path, strictjson.dumps({"model": model, "fits": [f.to_dict() for f in fits]})
        )
        for old in path.parent.glob(f"analytic-{model}-*.json"):
            if old != path:
                old.unlink(missing_ok=True)
    _BATCHES[key] = fits
    return fits


def _stats(values: Sequence[float]) -> dict[str, float]:
    arr = np.asarray(values, dtype=np.float64)
    return {
        "n": int(arr.size),
        "median": float(np.median(arr)),
        "p95": float(np.percentile(arr, 95)),
        "max": float(arr.max()),
        "mean": float(arr.mean()),
    }


def batch_report(model: str = "ggx", use_cache: bool = True) -> dict[str, Any]:
    """Relative fit errors of the batch (on the evaluation entries) per group.

    Groups: ``presets`` (the 100 MERL materials), ``study`` (the 400 study materials),
    ``synthesized`` (the 306 reconstructed from their coordinates).
    """
    t0 = time.perf_counter()
    fits = study_fits(model, use_cache)
    groups = {
        "presets": [f for f in fits if f.kind == "preset"],
        "study": [f for f in fits if f.in_study],
        "synthesized": [f for f in fits if f.kind == "synthesized"],
    }
    return {
        "model": model,
        "n_entries": BATCH_ENTRIES,
        "n_eval_entries": EVAL_ENTRIES,
        "summary": {
            g: _stats([f.eval_relative_error for f in items]) for g, items in groups.items()
        },
        "summary_fit_entries": {
            g: _stats([f.fit.relative_error for f in items]) for g, items in groups.items()
        },
        "fits": [f.to_dict() for f in fits],
        "seconds": time.perf_counter() - t0,
    }


# ---------------------------------------------------------------------- functionals


def _fits_by_name(model: str) -> dict[str, StudyFit]:
    return {f.name: f for f in study_fits(model)}


def training_set(model: str = "ggx") -> survey.TrainingSet:
    """Inputs :func:`to_vector` of the 346 rated stimuli with the study's scores."""
    data = survey.training_set()
    by_name = _fits_by_name(model)
    x = np.array([to_vector(by_name[stimulus_material(n)[0]].fit) for n in data.names])
    return survey.TrainingSet(data.names, x, np.asarray(data.y))


def train(model: str = "ggx") -> RBFNetworks:
    """The 14 functionals of the analytic inputs, with the paper's recipe."""
    data = training_set(model)
    return fit_all(data.x, data.y, PAPER_RECIPE)


def cross_validate(
    model: str = "ggx", folds: int = survey.DEFAULT_FOLDS, seed: int = 0
) -> dict[str, float]:
    """10-fold CV MSE per attribute of the paper's recipe on the analytic inputs.

    The folds depend on (n, folds, seed) only: the same as for the PCA functionals.
    """
    return survey.cross_validate(folds, seed, fit=survey.paper_recipe, data=training_set(model))


# --------------------------------------------------------------------------- editing


@dataclass(frozen=True)
class AnalyticEdit:
    """Outcome of :meth:`AnalyticEditor.edit`.

    Attributes
    ----------
    params
        The edited parameters.
    x
        Their functional inputs (5,), inside the hull.
    reached, achieved, message, inside_hull, start_clamped
        As in :class:`brdfedit.solver.SolveResult`.
    attributes
        All 14 normalised attributes after the edit.
    """

    params: fit.FitResult
    x: npt.NDArray[np.float64]
    reached: dict[str, bool]
    achieved: dict[str, float]
    message: str
    inside_hull: bool
    start_clamped: bool
    attributes: dict[str, float]


class AnalyticEditor:
    """The 14 sliders on an analytic model's parameters.

    The feasible set is the convex hull of the 400 study materials' input vectors
    (:func:`to_vector` of their fits); the functionals are :func:`train`'s, normalised
    by their extremes over that hull (:func:`hull_ranges`). The solve is
    :class:`brdfedit.solver.Solver`'s.

    Parameters
    ----------
    model
        ``"beckmann"`` or ``"ggx"``.
    n_refine
        Local optimisations per extreme in :func:`hull_ranges`.
    points, functionals
        Other hull points (n, 5) and functionals (default: the study's, :func:`train`).
    """

    def __init__(
        self,
        model: str = "ggx",
        n_refine: int = 4,
        points: npt.ArrayLike | None = None,
        functionals: RBFNetworks | None = None,
    ) -> None:
        from .hull import Hull
        from .solver import Solver

        if points is None:
            fits = [f for f in study_fits(model) if f.in_study]
            hull_points = np.array([to_vector(f.fit) for f in fits])
            names: tuple[str, ...] = tuple(f.name for f in fits)
        else:
            hull_points, names = np.asarray(points, dtype=np.float64), ()
        self.model = model
        self.hull = Hull(hull_points, names)
        self.functionals = train(model) if functionals is None else functionals
        self.normalisation = hull_ranges(self.hull, self.functionals, n_refine)
        self.solver = Solver(self.hull, self.functionals, self.normalisation)

    def attributes(self, params: fit.FitResult) -> dict[str, float]:
        """Normalised attributes (about [0, 1] inside the hull) of parameters."""
        values = self.solver.values(to_vector(params))
        return {a: float(v) for a, v in zip(ATTRIBUTES, values, strict=True)}

    def edit(
        self,
        params: fit.FitResult,
        targets: Mapping[str, float],
        hold: Sequence[str] = (),
    ) -> AnalyticEdit:
        """Set normalised attributes to targets, moving the parameters inside the hull.

        A start outside the hull is first moved to the nearest hull point and the
        message says so; colours follow :func:`from_vector`.
        """
        if params.model != self.model:
            raise InputError(f"parameters of model {params.model!r} given to a {self.model} editor")
        goals: dict[str | int, float] = {k: float(v) for k, v in targets.items()}
        result = self.solver.solve(to_vector(params), goals, list(hold))
        edited = from_vector(result.x, params)
        return AnalyticEdit(
            params=edited,
            x=result.x,
            reached=result.reached,
            achieved=result.achieved,
            message=result.message,
            inside_hull=result.inside_hull,
            start_clamped=result.start_clamped,
            attributes={a: float(v) for a, v in zip(ATTRIBUTES, result.values, strict=True)},
        )


def hull_ranges(hull: Any, functionals: RBFNetworks, n_refine: int = 4) -> Any:
    """Minimum and maximum of each functional over a hull (a :class:`~brdfedit.hull.Normalisation`).

    The functionals of the analytic inputs vary slowly over the hull (σ = 10 against
    inputs spanning about 1, so they are close to linear, and a linear function's
    extremes over a polytope are at vertices). So: evaluate at every hull point and
    facet centroid, then refine the ``n_refine`` best candidates of each extreme by a
    local SLSQP run inside the hull (:func:`brdfedit.hull.local_extreme`) and keep the
    best of all. Every study material therefore normalises into [0, 1].
    """
    from .hull import Normalisation, local_extreme

    candidates = np.concatenate([hull.points, hull.facet_centroids()])
    values = functionals.evaluate(candidates)
    n_attr = values.shape[1]
    lo, hi = np.empty(n_attr), np.empty(n_attr)
    arg_lo, arg_hi = np.empty((n_attr, N_COMPONENTS)), np.empty((n_attr, N_COMPONENTS))
    for j in range(n_attr):
        for sign, best_out, arg_out in ((1.0, lo, arg_lo), (-1.0, hi, arg_hi)):
            score = sign * values[:, j]
            order = np.argsort(score)
            best, best_x = float(score[order[0]]), candidates[order[0]].copy()
            for k in order[:n_refine]:
                start = hull.nudge(candidates[k], LOCAL_NUDGE)
                raw, x = local_extreme(hull, functionals, j, sign, start, maxiter=200)
                value = sign * raw
                if value < best:
                    best, best_x = value, x
            best_out[j], arg_out[j] = sign * best, best_x
    return Normalisation(tuple(ATTRIBUTES[:n_attr]), lo, hi, arg_lo, arg_hi)


@lru_cache(maxsize=2)
def editor(model: str = "ggx") -> AnalyticEditor:
    """A shared :class:`AnalyticEditor` per model (built once: a few seconds)."""
    return AnalyticEditor(model)


def functional_slice(
    functionals: RBFNetworks,
    attribute: str,
    base: npt.ArrayLike,
    n: int = 64,
    ks_range: tuple[float, float] = (1e-3, 10.0),
    alpha_range: tuple[float, float] = (fit.ALPHA_MIN, fit.ALPHA_MAX),
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """The Fig. 14 view: one functional over (specular luminance, roughness).

    Parameters
    ----------
    functionals
        E.g. :func:`train`'s.
    attribute
        Key of :data:`brdfedit.functionals.ATTRIBUTES`.
    base
        Input vector (5,) whose other inputs are held (e.g. ``to_vector(fit)``).
    n
        Grid points per axis (log-spaced).
    ks_range, alpha_range
        Ranges of Y(ks) and α.

    Returns
    -------
    ks, alpha, values
        Axes (n,), (n,) and the raw functional values (n_alpha, n_ks).
    """
    if attribute not in ATTRIBUTES:
        raise InputError(f"unknown attribute {attribute!r} (known: {', '.join(ATTRIBUTES)})")
    if n < 2:
        raise InputError(f"grid size must be >= 2, got {n}")
    ks = np.geomspace(*ks_range, n)
    alpha = np.geomspace(*alpha_range, n)
    values = functionals.evaluate(slice_inputs(base, ks, alpha))[..., ATTRIBUTES.index(attribute)]
    return ks, alpha, values


def slice_inputs(
    base: npt.ArrayLike, ks: npt.ArrayLike, alpha: npt.ArrayLike
) -> npt.NDArray[np.float64]:
    """Input vectors (n_alpha, n_ks, 5) of ``base`` with Y(ks) and α set on a grid."""
    k = np.asarray(ks, dtype=np.float64).reshape(-1)
    a = np.asarray(alpha, dtype=np.float64).reshape(-1)
    x = np.broadcast_to(
        np.asarray(base, dtype=np.float64).reshape(N_COMPONENTS), (a.size, k.size, N_COMPONENTS)
    ).copy()
    x[..., 1] = ((np.log10(k) - _KS_LOG_MIN) / _KS_LOG_SPAN)[None, :]
    x[..., 2] = ((np.log10(a) - _ALPHA_LOG_MIN) / _ALPHA_LOG_SPAN)[:, None]
    return x
