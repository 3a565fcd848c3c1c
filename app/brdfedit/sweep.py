"""Attribute sweeps (paper Fig. 11) and perceptual interpolation (Fig. 10), headless.

Sweep
    :func:`sweep` moves one attribute of a material from its current value to a target
    in N equal steps, each solved by :mod:`brdfedit.solver` from the previous step
    (inside the hull of the MERL materials). A step whose target the hull does not
    allow is marked ``reached=False``; :func:`hull_stop` gives the first such step.

Interpolation (DESIGN §8)
    :func:`interpolate` builds two rows from A to B with N steps (N + 1 frames,
    t = k/N):

    - *linear*: ``x(t) = (1 − t)·x_A + t·x_B`` in the PC space, the a and b components
      interpolated the same way (all of (L, a, b) per component);
    - *perceptual*: targets ``ŷ(t) = (1 − t)·ŷ(A) + t·ŷ(B)`` for the 14 normalised
      attributes, each interior step found from the previous one by a local
      minimisation of ``Σ_k (ŷ_k(x) − ŷ_k(t))² + μ‖x − x_prev‖²`` inside the hull;
      a and b as in the linear row. The end frames are A and B themselves.

Uniformity
    :func:`uniformity` is the coefficient of variation (population standard deviation
    over mean) of the per-step image differences, each the mean over pixels of CIE
    ΔE2000 between successive sRGB frames (colour-science: sRGB → XYZ → CIELab under
    D65). 0 means every step changes the picture equally.

Tables for display or saving come from :func:`step_tables` (relative to the source
material, as the editor shows an edit) and :func:`plain_tables` (the 5-component
reconstruction, used for both interpolation rows so that they are reconstructed alike).
"""

from __future__ import annotations

import itertools
import logging
import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field, replace
from numbers import Real
from typing import Any

import numpy as np
import numpy.typing as npt

from .colours import delta_e2000, display_srgb_to_cielab
from .errors import InputError
from .functionals import ATTRIBUTES
from .gamut import DEFAULT_GAMUT
from .material import Material, residual_weight_for
from .space import Space

__all__ = [
    "FLIP_EXTRA",
    "MAX_STEPS",
    "Interpolation",
    "InterpolationStep",
    "SweepStep",
    "flip_differences",
    "frame_differences",
    "hull_stop",
    "interpolate",
    "plain_tables",
    "read_back",
    "step_tables",
    "sweep",
    "uniformity",
    "uniformity_of",
]

#: The extra that brings NVIDIA's ꟻLIP (PyPI ``flip-evaluator``).
FLIP_EXTRA = "export"

_LOG = logging.getLogger(__name__)

#: Most steps a sweep or an interpolation takes.
MAX_STEPS = 64
#: Weight of the proximity term of the perceptual step (keeps the path local).
_PROXIMITY = 1e-4
#: A step's attribute counts as reached within this (the solver's tolerance).
_TOL = 0.01


def _check_steps(steps: object) -> int:
    if isinstance(steps, bool) or not isinstance(steps, (int, np.integer)):
        raise InputError(f"steps must be an integer, got {steps!r}")
    if not 1 <= int(steps) <= MAX_STEPS:
        raise InputError(f"steps must be within 1..{MAX_STEPS}, got {steps}")
    return int(steps)


# --------------------------------------------------------------------------- sweep


@dataclass(frozen=True)
class SweepStep:
    """One frame of a sweep.

    Attributes
    ----------
    index
        0 for the start, then 1..N.
    target
        The requested normalised value of the swept attribute (the start's own value
        at index 0).
    achieved
        Its value at this step.
    reached
        Whether ``|achieved − target| ≤ 0.01``.
    x
        (5,) coordinates ``L/100``.
    lab
        (5, 3) coordinates (a, b of the material kept).
    attributes
        All 14 normalised values at this step.
    message
        The solver's note (why a target was not reached, a start moved into the hull).
    """

    index: int
    target: float
    achieved: float
    reached: bool
    x: npt.NDArray[np.float64]
    lab: npt.NDArray[np.float64]
    attributes: dict[str, float]
    message: str = ""

    def to_dict(self) -> dict[str, Any]:
        """Plain data (for JSON)."""
        return {
            "index": self.index,
            "target": self.target,
            "achieved": self.achieved,
            "reached": self.reached,
            "x": [float(v) for v in self.x],
            "attributes": dict(self.attributes),
            "message": self.message,
        }


def _attribute_key(attr: object) -> str:
    if not isinstance(attr, str) or attr not in ATTRIBUTES:
        raise InputError(f"unknown attribute {attr!r} (known: {', '.join(ATTRIBUTES)})")
    return attr


def _check_target(value: object, what: str) -> float:
    if isinstance(value, bool) or not isinstance(value, Real):
        raise InputError(f"{what} must be a number, got {value!r}")
    number = float(value)
    if not (math.isfinite(number) and 0.0 <= number <= 1.0):
        raise InputError(f"{what} must be in [0, 1], got {value!r}")
    return number


def _values(x: npt.ArrayLike) -> npt.NDArray[np.float64]:
    from .solver import default_solver

    return np.asarray(default_solver().values(np.asarray(x, dtype=np.float64)))


def _as_dict(values: npt.NDArray[np.float64]) -> dict[str, float]:
    return {k: float(v) for k, v in zip(ATTRIBUTES, values, strict=True)}


def sweep(
    material: Material,
    attr: str,
    to: float,
    steps: int,
    gamut: str = DEFAULT_GAMUT,
    hold: Sequence[str] | None = None,
) -> list[SweepStep]:
    """Move ``attr`` of ``material`` to ``to`` in ``steps`` equal steps.

    Step k targets ``v0 + (to − v0)·k/steps`` (v0 the current value) and is solved
    from step k − 1 (the first from the material's current coordinates), by the solver
    an edit in ``gamut`` uses (:meth:`Material.solver`): by default a material from
    outside the MERL gamut moves in its own edit hull, locally, as ``brdfedit edit``
    moves it; ``"merl"`` first moves it to the MERL hull's nearest point. The material
    itself is not changed. ``hold`` (default the material's locks but ``attr``) are
    kept at their values at the start, as an edit holds them.

    Returns
    -------
    list of SweepStep
        ``steps + 1`` entries, the start first.

    Raises
    ------
    InputError
        Unknown attribute, target outside [0, 1], steps outside 1..64, unknown gamut.
    """
    key = _attribute_key(attr)
    goal = _check_target(to, "target")
    n = _check_steps(steps)
    solver = material.solver(gamut)
    column = ATTRIBUTES.index(key)
    held = tuple(k for k in (sorted(material.locks) if hold is None else hold) if k != key)
    lab0 = material.lab
    x = material.x.copy()
    values = _values(x)
    start = float(values[column])
    out = [SweepStep(0, start, start, True, x.copy(), lab0.copy(), _as_dict(values), "start")]
    for k in range(1, n + 1):
        target = start + (goal - start) * k / n
        # The solver accepts targets in [0, 1]; a start slightly outside (a material
        # beyond the hull's range) only affects the first targets.
        clipped = min(max(target, 0.0), 1.0)
        result = solver.solve(x, {key: clipped}, hold=held)
        x = np.asarray(result.x, dtype=np.float64)
        values = np.asarray(result.values, dtype=np.float64)
        lab = lab0.copy()
        lab[:, 0] = 100.0 * x
        achieved = float(values[column])
        reached = abs(achieved - target) <= _TOL
        if not reached:
            _LOG.info("sweep of %s: step %d stopped short (%s)", key, k, result.message)
        out.append(
            SweepStep(k, target, achieved, reached, x.copy(), lab, _as_dict(values), result.message)
        )
    return out


def read_back(step: SweepStep, lab: npt.ArrayLike, attr: str) -> SweepStep:
    """``step`` as the file saved from it reads: coordinates ``lab`` (5, 3) (its
    table's projection), their attributes, and ``achieved``/``reached`` of ``attr``
    judged on them."""
    coords = np.array(lab, dtype=np.float64).reshape(step.lab.shape)
    x = coords[:, 0] / 100.0
    values = _values(x)
    achieved = float(values[ATTRIBUTES.index(_attribute_key(attr))])
    reached = step.index == 0 or abs(achieved - step.target) <= _TOL
    return replace(
        step,
        achieved=achieved,
        reached=reached,
        x=x,
        lab=coords,
        attributes=_as_dict(values),
    )


def hull_stop(steps: Sequence[SweepStep]) -> int | None:
    """Index of the first step whose target the hull did not allow (None: all reached)."""
    for step in steps:
        if not step.reached:
            return step.index
    return None


# -------------------------------------------------------------------- interpolation


@dataclass(frozen=True)
class InterpolationStep:
    """One frame of an interpolation row.

    Attributes
    ----------
    t
        Position in [0, 1] (0 = A, 1 = B).
    lab
        (5, 3) coordinates.
    attributes
        The 14 normalised values at this frame.
    targets
        The attribute targets ŷ(t) (perceptual row; the straight line in attribute
        space); for the linear row the same line, for reference.
    attribute_error
        ``‖ŷ(x) − ŷ(t)‖`` over the 14 attributes (normalised units).
    """

    t: float
    lab: npt.NDArray[np.float64]
    attributes: dict[str, float]
    targets: dict[str, float]
    attribute_error: float

    @property
    def x(self) -> npt.NDArray[np.float64]:
        """(5,) coordinates ``L/100``."""
        return self.lab[:, 0] / 100.0

    def to_dict(self) -> dict[str, Any]:
        """Plain data (for JSON)."""
        return {
            "t": self.t,
            "x": [float(v) for v in self.x],
            "attributes": dict(self.attributes),
            "attribute_error": self.attribute_error,
        }


@dataclass(frozen=True)
class Interpolation:
    """The two rows from A to B (see the module docstring)."""

    name_a: str
    name_b: str
    linear: list[InterpolationStep]
    perceptual: list[InterpolationStep]
    notes: list[str] = field(default_factory=list)
    #: Optional third row, straight in the (aligned) PC coefficients α per channel,
    #: Nielsen et al.'s space itself (``interpolate(..., pc_row=True)``).
    pc_linear: list[InterpolationStep] = field(default_factory=list)

    @staticmethod
    def _attribute_steps(row: Sequence[InterpolationStep]) -> list[float]:
        vec = [np.array([s.attributes[k] for k in ATTRIBUTES]) for s in row]
        return [float(np.linalg.norm(b - a)) for a, b in itertools.pairwise(vec)]

    def rows(self) -> dict[str, list[InterpolationStep]]:
        """The rows by name: ``linear``, ``perceptual`` (and ``pc_linear`` when made)."""
        out = {"linear": self.linear, "perceptual": self.perceptual}
        if self.pc_linear:
            out["pc_linear"] = self.pc_linear
        return out

    def attribute_step_sizes(self) -> dict[str, list[float]]:
        """Per row, the attribute-space length of each step (normalised units)."""
        return {k: self._attribute_steps(v) for k, v in self.rows().items()}

    def to_dict(self) -> dict[str, Any]:
        """Plain data (for JSON)."""
        sizes = self.attribute_step_sizes()
        out: dict[str, Any] = {"a": self.name_a, "b": self.name_b, "steps": len(self.linear) - 1}
        out.update({k: [s.to_dict() for s in v] for k, v in self.rows().items()})
        return {
            **out,
            "attribute_step_sizes": sizes,
            "attribute_step_cv": {k: _cv(v) for k, v in sizes.items()},
            "notes": list(self.notes),
        }


def _cv(values: Sequence[float]) -> float:
    arr = np.asarray(values, dtype=np.float64)
    mean = float(arr.mean()) if arr.size else 0.0
    if arr.size == 0 or mean == 0.0:
        return 0.0
    return float(arr.std() / mean)


def _perceptual_step(
    x_prev: npt.NDArray[np.float64], target: npt.NDArray[np.float64]
) -> npt.NDArray[np.float64]:
    from . import functionals, hull

    nets = functionals.load_released()
    norm = hull.load_normalisation()
    h = hull.load_hull()
    scale = np.asarray(norm.scale, dtype=np.float64)
    lo = np.asarray(norm.lo, dtype=np.float64)

    def objective(x: npt.NDArray[np.float64]) -> tuple[float, npt.NDArray[np.float64]]:
        raw, grad = nets.value_and_gradient(x)
        r = (np.asarray(raw) - lo) * scale - target
        d = x - x_prev
        value = float(r @ r + _PROXIMITY * (d @ d))
        gradient = 2.0 * (r * scale) @ np.asarray(grad) + 2.0 * _PROXIMITY * d
        return value, gradient

    start = x_prev if bool(h.contains(x_prev)) else h.project(x_prev)
    return np.asarray(h.minimize(objective, start, ftol=1e-12, maxiter=200).x, dtype=np.float64)


def interpolate(a: Material, b: Material, steps: int, pc_row: bool = False) -> Interpolation:
    """The linear and the perceptual rows from ``a`` to ``b`` (current states).

    Parameters
    ----------
    a, b
        The end materials.
    steps
        Steps N (1..64); each row has N + 1 frames, ``t = k/N``.
    pc_row
        Also make the row straight in the PC coefficients α (per channel, aligned
        basis): the space Nielsen et al. interpolate in, which the paper's Fig. 10
        names; x = L/100 is a cube-root-like function of α, so this row differs from
        the linear one.

    Returns
    -------
    Interpolation
    """
    n = _check_steps(steps)
    lab_a, lab_b = a.lab, b.lab
    y_a, y_b = _values(a.x), _values(b.x)
    ts = [k / n for k in range(n + 1)]
    notes: list[str] = []
    linear: list[InterpolationStep] = []
    perceptual: list[InterpolationStep] = []
    x_prev = a.x.copy()
    for t in ts:
        target = (1.0 - t) * y_a + t * y_b
        lab_lin = (1.0 - t) * lab_a + t * lab_b
        values = _values(lab_lin[:, 0] / 100.0)
        linear.append(
            InterpolationStep(
                t,
                lab_lin,
                _as_dict(values),
                _as_dict(target),
                float(np.linalg.norm(values - target)),
            )
        )
        lab_p = lab_lin.copy()
        if 0.0 < t < 1.0:
            x_prev = _perceptual_step(x_prev, target)
            lab_p[:, 0] = 100.0 * x_prev
        values_p = _values(lab_p[:, 0] / 100.0)
        perceptual.append(
            InterpolationStep(
                t,
                lab_p,
                _as_dict(values_p),
                _as_dict(target),
                float(np.linalg.norm(values_p - target)),
            )
        )
    pc_linear: list[InterpolationStep] = []
    if pc_row:
        space = a.space
        alpha_a, alpha_b = space.lab_to_alpha(lab_a), space.lab_to_alpha(lab_b)
        for t in ts:
            target = (1.0 - t) * y_a + t * y_b
            lab_pc = space.alpha_to_lab((1.0 - t) * alpha_a + t * alpha_b)
            values = _values(lab_pc[:, 0] / 100.0)
            error = float(np.linalg.norm(values - target))
            pc_linear.append(
                InterpolationStep(t, lab_pc, _as_dict(values), _as_dict(target), error)
            )
    worst = max(s.attribute_error for s in perceptual[1:-1]) if n > 1 else 0.0
    if worst > _TOL * math.sqrt(len(ATTRIBUTES)):
        notes.append(
            f"perceptual row: the straight line in attribute space is not attainable "
            f"everywhere inside the hull (largest attribute error {worst:.3f})"
        )
    return Interpolation(a.name, b.name, linear, perceptual, notes, pc_linear)


# -------------------------------------------------------------------------- tables


def step_tables(
    material: Material, labs: Sequence[npt.ArrayLike]
) -> Iterator[npt.NDArray[np.float32]]:
    """Display tables (float32 (3, 90, 90, 180)) of ``material`` at coordinates ``labs``.

    Reconstructed relative to the material's source with the editor's residual rule
    (:func:`brdfedit.material.residual_weight_for`), as :meth:`Material.rgb_table`.
    The same array is reused and overwritten for each item.
    """
    fast = material.space.fast_reconstructor(material.projection, material.source)
    out = np.empty((3, 90, 90, 180), dtype=np.float32)
    for lab in labs:
        coords = np.asarray(lab, dtype=np.float64)
        weight = (
            material.residual_override
            if material.residual_override is not None
            else residual_weight_for(coords[:, 0] / 100.0, material.x_source)
        )
        yield fast.table(coords, float(weight), out=out)


def plain_tables(space: Space, labs: Sequence[npt.ArrayLike]) -> Iterator[npt.NDArray[np.float32]]:
    """Display tables of the plain 5-component reconstruction at ``labs`` (no source)."""
    fast = space.fast_reconstructor(None)
    out = np.empty((3, 90, 90, 180), dtype=np.float32)
    for lab in labs:
        yield fast.table(np.asarray(lab, dtype=np.float64), out=out)


# ---------------------------------------------------------------------- uniformity


def _lab_image(image: npt.ArrayLike) -> npt.NDArray[np.float64]:
    arr = np.asarray(image)
    if arr.ndim != 3 or arr.shape[2] not in (3, 4):
        raise InputError(f"an image must be (H, W, 3) or (H, W, 4), got {arr.shape}")
    return display_srgb_to_cielab(arr[..., :3])


def frame_differences(images: Sequence[npt.ArrayLike]) -> list[float]:
    """Mean per-pixel ΔE2000 between successive sRGB frames (uint8 0..255 or float 0..1).

    Raises
    ------
    InputError
        Fewer than two frames, or frames of different sizes.
    """
    if len(images) < 2:
        raise InputError(f"need at least two frames, got {len(images)}")
    labs = [_lab_image(im) for im in images]
    if any(lab.shape != labs[0].shape for lab in labs):
        raise InputError("all frames must have the same size")
    return [float(np.mean(delta_e2000(p, q))) for p, q in itertools.pairwise(labs)]


def uniformity(images: Sequence[npt.ArrayLike]) -> float:
    """Coefficient of variation of :func:`frame_differences` (std/mean, population std).

    0 for perfectly even steps; larger is less even. 0 too when no frame changes.
    """
    return _cv(frame_differences(images))


def uniformity_of(steps: Sequence[float]) -> float:
    """Coefficient of variation (population std / mean) of per-step differences; 0 when
    none changes. The measure :func:`uniformity` takes of ΔE2000 steps, for any metric."""
    return _cv(steps)


def flip_differences(images: Sequence[npt.ArrayLike]) -> list[float]:
    """Mean ꟻLIP between successive sRGB frames (uint8 0..255 or float 0..1).

    NVIDIA's ꟻLIP (Andersson et al. 2020, PyPI ``flip-evaluator``) is a difference
    metric made for alternating rendered images: 0 = identical, 1 = most different.
    It is taken in its LDR mode on the sRGB frames with its default viewing conditions
    (67 pixels per degree), each frame against the one before as the reference.

    Raises
    ------
    InputError
        Fewer than two frames, frames of different sizes, or flip-evaluator missing.
    """
    try:
        import flip_evaluator
    except ImportError:
        raise InputError(
            f"ꟻLIP needs flip-evaluator (pip install 'brdfedit[{FLIP_EXTRA}]')"
        ) from None
    if len(images) < 2:
        raise InputError(f"need at least two frames, got {len(images)}")
    frames = []
    for image in images:
        arr = np.asarray(image)
        if arr.ndim != 3 or arr.shape[2] not in (3, 4):
            raise InputError(f"an image must be (H, W, 3) or (H, W, 4), got {arr.shape}")
        arr = arr[..., :3]
        scaled = arr / 255.0 if arr.dtype == np.uint8 else arr
        frames.append(np.ascontiguousarray(np.clip(scaled, 0.0, 1.0), dtype=np.float32))
    if any(f.shape != frames[0].shape for f in frames):
        raise InputError("all frames must have the same size")
    out = []
    for reference, test in itertools.pairwise(frames):
        _, mean, _ = flip_evaluator.evaluate(reference, test, "LDR", applyMagma=False)
        out.append(float(mean))
    return out
