"""One edited material: its source, its coordinates, its edit history.

This is the object the editor and scripts work with::

    from brdfedit import Material

    m = Material.open("blue-metallic-paint2")      # a preset name or a .binary path
    print(m.attributes()["metallic"])              # normalised, in [0, 1]
    result = m.edit({"metallic": 0.3}, hold=["bright"])
    m.shift_ab(5.0, 0.0)                           # a redder colour
    m.save("less-metallic.binary")

Attribute edits move the achromatic coordinates x = L/100 inside the material's edit
hull (:mod:`brdfedit.solver`, :mod:`brdfedit.gamut`): the convex hull of the MERL
materials plus the material's own source point, so a material from elsewhere can stay
where it is and its edits move locally (``gamut="merl"`` keeps the MERL hull alone, the
start first moved to its nearest point). Colour edits change a and b only. Every change
is a history entry that :meth:`Material.undo` and :meth:`Material.redo` walk.
"""

from __future__ import annotations

import errno
import logging
import os
import stat
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from . import fileio, merl, nbrdf
from .colours import encode_srgb, srgb_to_cielab
from .constants import N_COMPONENTS
from .errors import DatasetError, InputError, MerlFormatError
from .gamut import DEFAULT_GAMUT, GAMUTS, OUTSIDE_TOL, GamutResult
from .space import FastReconstructor, Projection, Space, load_space

if TYPE_CHECKING:
    from .hull import Hull

__all__ = [
    "CARRY_TOL",
    "COLOUR_MODES",
    "KEEP_COLOUR_TOL",
    "MAX_AB_SHIFT",
    "READBACK_ATTRIBUTE_TOL",
    "RESIDUAL_ATTRIBUTE_RANGE",
    "RESIDUAL_DISTANCE",
    "EditResult",
    "GamutResult",
    "HistoryEntry",
    "Material",
    "SavedState",
    "check_material_path",
    "open_source",
    "residual_fade",
    "residual_weight_for",
    "srgb_to_cielab",
]

#: RMS change of the 14 normalised attributes (MERL scale) over which an edit lets go
#: of the source's residual: the kept share is 1 − smoothstep(rms / this), so 1 at the
#: source, flat there (no first-step jump), 0.5 at rms = 0.125 and 0 from 0.25 on.
#: Chosen by measurement (``benchmarks/bench_residual.py``, docs/residual-rule.md).
RESIDUAL_ATTRIBUTE_RANGE = 0.25

#: The same fall-off in x = L/100, used only when the attribute models cannot be
#: loaded: 0.25 × the measured median ratio ‖Δx‖ / rms(Δŷ) ≈ 1.7 of small edits.
RESIDUAL_DISTANCE = 0.43

#: Weight of the size of the a/b shifts against the colour error (in a*, b* units)
#: when :meth:`Material.shift_ab` fits them.
_COLOUR_PENALTY = 1e-5
#: Below this chroma C* a material counts as without colour: scaling it does nothing.
_MIN_CHROMA = 1e-6

#: The colour modes of an attribute edit (:meth:`Material.edit`).
COLOUR_MODES = ("follow", "keep")
#: ``colour="keep"`` restores the albedo's a*, b* to within this (CIELab units)…
KEEP_COLOUR_TOL = 0.05
#: … in at most this many Gauss-Newton steps (each one batched albedo of 11 states).
KEEP_COLOUR_STEPS = 5

log = logging.getLogger(__name__)

#: Largest colour shift |Δa*|, |Δb*| a colour edit accepts (CIELab units; the colours of
#: real surfaces span about ±128).
MAX_AB_SHIFT = 500.0
#: A state is refused when the file it would write does not carry what it promises:
#: an attribute the state asks for (a target, or for a colour edit every attribute)
#: reads back further than this from it (normalised units, the solver's tolerance).
#: What a save *reports* is the read-back itself, with no tolerance (:meth:`Material.save`).
READBACK_ATTRIBUTE_TOL = 0.01
#: A target counts as carried by the saved file within this (the solver's tolerance).
CARRY_TOL = READBACK_ATTRIBUTE_TOL
#: Edits :meth:`Material.edit_carried` may re-aim so that the saved file carries its
#: targets (each costs one solve and one read-back, about 1 s).
CARRY_TRIES = 4
#: A state brought into the MERL gamut must read back at most this far outside it
#: (units of x): half the distance at which a file is reported outside.
GAMUT_READBACK_MARGIN = 0.5 * OUTSIDE_TOL
#: Read-backs :meth:`Material.bring_into_gamut` spends aiming its saved table inside by
#: correcting the aim with the read-back's drift, before it moves further in instead.
GAMUT_READBACK_TRIES = 6
#: Share of the way to the hull's centre the aim moves inwards per read-back that
#: lands outside (beyond the read-back's own distance outside): about 5e-4 in x.
GAMUT_INWARD_NUDGE = 1e-3
#: After :data:`GAMUT_READBACK_TRIES`, the aim moves this share of the way to the hull's
#: centre, doubled per further read-back, until the read-back lies inside (the centre
#: itself is reached after at most 10 more).
GAMUT_INWARD_STEP = 0.002


def residual_fade(distance: float, scale: float) -> float:
    """``1 − smoothstep(distance / scale)``: 1 at 0 with zero slope, 0 from ``scale`` on."""
    t = min(max(distance / scale, 0.0), 1.0)
    return float(1.0 - t * t * (3.0 - 2.0 * t))


def residual_weight_for(x: npt.ArrayLike, x_source: npt.ArrayLike) -> float:
    """Share of the source's residual an edited material keeps, in [0, 1].

    The residual is the source's detail that its 5 components cannot hold (e.g. a
    sharp highlight). It fades with how far the edit moved the material's *look*: the
    RMS change r of the 14 normalised attributes (MERL scale) between ``x`` and
    ``x_source``, as ``w = 1 − smoothstep(r / RESIDUAL_ATTRIBUTE_RANGE)``. So:

    - w = 1 at the source, and 1 − w grows as r² for small edits: the first nudge is no
      bigger a jump than the next ones (the old rule exp(−‖Δx‖/0.15) lost most residual
      on the first step);
    - a ±0.05 single-attribute edit (r ≈ 0.02–0.08 on the test materials) keeps
      ≥ 0.78 of it (measured: median 0.93 in-hull, 0.91 out-of-hull; 0.36 for one
      edit near an attribute's extreme that moves all attributes by r ≈ 0.15);
    - from r = 0.25 on, none is kept: a MERL material's residual moved to another
      material's coordinates that far away makes its image worse, not better, so an
      old highlight does not linger on a material made rough.

    Measured in attribute units rather than in x because the same 0.05 nudge moves x
    by 0.03 to 0.16 depending on the material, but the attributes by a similar RMS.
    Colour-only edits (a, b) leave x, so they keep all of the residual. When the
    attribute models cannot be loaded, the same fall-off applies to ‖Δx‖ over
    :data:`RESIDUAL_DISTANCE`.

    Parameters
    ----------
    x, x_source
        Current and source coordinates x = L/100, shape (5,).

    Returns
    -------
    float
        The kept share, 1.0 exactly when ``x == x_source``.
    """
    point = np.asarray(x, dtype=np.float64).reshape(N_COMPONENTS)
    source = np.asarray(x_source, dtype=np.float64).reshape(N_COMPONENTS)
    if np.array_equal(point, source):
        return 1.0
    try:
        from .solver import default_solver

        values = default_solver().values(np.stack([point, source]))
    except (ImportError, OSError, DatasetError) as exc:
        log.warning("attribute models unavailable (%s); residual fades with distance in x", exc)
        return residual_fade(float(np.linalg.norm(point - source)), RESIDUAL_DISTANCE)
    rms = float(np.sqrt(np.mean((values[0] - values[1]) ** 2)))
    return residual_fade(rms, RESIDUAL_ATTRIBUTE_RANGE)


def check_material_path(spec: str) -> None:
    """Refuse a material argument that names something other than a regular file.

    A FIFO, a device (``/dev/zero``, ``/dev/stdin``), a folder, a dangling symlink or a
    symlink loop is named as such (reading it would say "bad file size … 0 bytes", or
    "neither a file nor a preset"). A name that is not there is left to the preset
    lookup.

    Raises
    ------
    MerlFormatError
        One line: the path, what was expected and what was found.
    """
    expected = "a regular MERL .binary file"
    try:
        lst = os.lstat(spec)
    except (OSError, ValueError):
        return  # not there (a preset name?), or a name too long: the opener says so
    mode = lst.st_mode
    if stat.S_ISLNK(mode):
        try:
            mode = os.stat(spec).st_mode
        except OSError as exc:
            if exc.errno == errno.ELOOP:
                found = "a symlink loop"
            else:
                found = f"a dangling symlink (to {os.readlink(spec)}, which does not exist)"
            raise MerlFormatError(spec, "file", expected, found) from None
    if not stat.S_ISREG(mode):
        raise MerlFormatError(spec, "file", expected, fileio.kind_of(mode))


def open_source(spec: str | os.PathLike[str]) -> tuple[merl.MerlBRDF, str]:
    """Read a MERL file or a neural BRDF (``.h5`` with its ``.json``, decoded to the MERL
    grid by :func:`brdfedit.nbrdf.decode`), or evaluate a preset when ``spec`` names one.

    Returns
    -------
    table, name
        The table and a display name (file stem or preset name).

    Raises
    ------
    MerlFormatError
        For a malformed file, a path to something other than a regular file (see
        :func:`check_material_path`), or a name that is neither a file nor a preset.
    InputError
        For a bad neural-BRDF pair (see :func:`brdfedit.nbrdf.open_file`).
    """
    check_material_path(os.fspath(spec))
    path = Path(spec)
    longest = max((len(os.fsencode(part)) for part in path.parts), default=0)
    if longest > fileio.MAX_NAME_BYTES:
        raise MerlFormatError(
            path, "file name", f"at most {fileio.MAX_NAME_BYTES} bytes", f"{longest} bytes"
        )
    # os.path.exists, not Path.exists: an over-long name is "not there", not a traceback.
    if os.path.exists(path):
        if nbrdf.is_neural_file(path):
            # Decoded once per file version, by the presets' decoder (nbrdf.decode).
            log.debug("opening %s as a neural BRDF", path)
            return nbrdf.decode(path), path.stem
        log.debug("opening %s as a MERL file", path)
        return merl.read(path), path.stem
    text = os.fspath(spec)
    looks_like_name = (
        os.sep not in text
        and "/" not in text
        and not text.endswith(".binary")
        and not text.lower().endswith(nbrdf.NEURAL_SUFFIXES)
    )
    if looks_like_name:
        try:
            names = nbrdf.list_materials()
        except InputError as exc:
            log.info("%s: no file, and the preset list is unavailable (%s)", text, exc)
            names = []
        if text in names:
            log.debug("opening %s as a preset (no file of that name)", text)
            return nbrdf.preset(text), text
    expected = "an existing MERL .binary or neural-BRDF .h5 file, or a preset name"
    raise MerlFormatError(path, "file", expected, "neither")


@dataclass(frozen=True)
class HistoryEntry:
    """One state of the material: coordinates and what led to them."""

    label: str
    lab: npt.NDArray[np.float64]


@dataclass(frozen=True)
class SavedState:
    """What the last :meth:`Material.save` wrote, and what re-opening it reads.

    Attributes
    ----------
    path
        The file written.
    index
        The history index that was saved.
    lab
        (5, 3) the state's coordinates.
    readback
        (5, 3) the coordinates the written table projects to: :meth:`Space.project` of
        the very table written, the computation re-opening the file does (it is
        deterministic), so ``brdfedit info FILE`` reads exactly these.
    valid_entries
        Measured entries of the written table.
    """

    path: Path
    index: int
    lab: npt.NDArray[np.float64]
    readback: npt.NDArray[np.float64]
    valid_entries: int


@dataclass(frozen=True)
class EditResult:
    """Outcome of an attribute edit.

    Attributes
    ----------
    reached
        Attribute → whether its target was met within the tolerance (0.01).
    achieved
        Attribute → normalised value after the edit (targets and held ones).
    inside_hull
        Whether the new point satisfies A·x ≤ b + 1e-9.
    solve_ms
        Solver wall time in milliseconds.
    message
        Human-readable note (e.g. why a target is unreachable); empty when all is met.
    start_clamped
        Whether the start was outside the hull edited in and first moved to its
        nearest point (only with ``gamut="merl"`` on a material from outside it, or a
        state put outside with :meth:`Material.set_lab`).
    gamut
        The feasible set used, ``"own"`` or ``"merl"``.
    stopped_local
        Whether the edit stopped short of a target to stay within the trust radius of
        a material from outside the MERL gamut (the message says how far it needed).
    others
        The mode the other attributes moved in (``"free"`` or ``"still"``).
    others_moved
        Attribute → change ``ŷ(after) − ŷ(before)`` of each one neither set nor held:
        what the edit cost the others.
    held
        The attributes held (``hold`` and the locks).
    colour
        ``"follow"`` or ``"keep"`` (see :meth:`Material.edit`).
    colour_delta_e
        With ``colour="keep"``: the albedo's remaining ΔE*ab in a*, b* (else None).
    """

    reached: dict[str, bool]
    achieved: dict[str, float]
    inside_hull: bool
    solve_ms: float
    message: str = ""
    start_clamped: bool = False
    gamut: str = DEFAULT_GAMUT
    stopped_local: bool = False
    others: str = "free"
    others_moved: dict[str, float] = field(default_factory=dict)
    held: tuple[str, ...] = ()
    colour: str = "follow"
    colour_delta_e: float | None = None

    @property
    def others_max(self) -> float:
        """Largest ``|Δŷ|`` of the attributes neither set nor held (0.0 when none)."""
        return max((abs(v) for v in self.others_moved.values()), default=0.0)


def _attributes_backend() -> tuple[Any, Any, Any]:
    # Imported lazily: the space and IO work without the study data loaded.
    from . import functionals, hull

    return functionals, hull, functionals.load_released()


@dataclass(eq=False)
class Material:
    """An editable material.

    Parameters
    ----------
    source
        The table it was opened from.
    name
        Display name.
    space
        The control space (default: the cached one, built on first use).
    """

    source: merl.MerlBRDF
    name: str = "material"
    space: Space = field(default_factory=load_space)
    path: Path | None = None
    #: Fixed share of the source's residual to keep, instead of the distance rule.
    residual_override: float | None = None
    #: Locked attributes: every move of the material keeps them (the one lock rule,
    #: :meth:`_keep_locks`): attribute edits hold them, and jumps, sweep steps and
    #: contour walks are moved to the nearest point that keeps them.
    locks: frozenset[str] = frozenset()
    projection: Projection = field(init=False)
    _history: list[HistoryEntry] = field(init=False, default_factory=list)
    _index: int = field(init=False, default=0)
    _saved_index: int = field(init=False, default=0)
    _fast_rec: FastReconstructor | None = field(init=False, default=None, repr=False)
    _edit_hull: Any = field(init=False, default=None, repr=False)
    _own_solver: Any = field(init=False, default=None, repr=False)
    _reach: dict[str, tuple[float, float]] | None = field(init=False, default=None, repr=False)
    _source_distance: float | None = field(init=False, default=None, repr=False)
    _distance_memo: tuple[bytes, float] | None = field(init=False, default=None, repr=False)
    _albedo_memo: tuple[object, npt.NDArray[np.float64]] | None = field(
        init=False, default=None, repr=False
    )
    #: The last coordinates (with residual weight) that passed check_readback, and
    #: their table's values on the space's entries.
    _checked_memo: tuple[object, npt.NDArray[np.float64]] | None = field(
        init=False, default=None, repr=False
    )
    #: Coordinates (with residual weight) whose promise is narrower than "every
    #: attribute as the state's": an edit's targets, or nothing for a gamut mapping
    #: (whose report is its read-back) → the attribute values the saved file must carry.
    _promises: dict[object, dict[str, float]] = field(init=False, default_factory=dict, repr=False)
    _last_save: SavedState | None = field(init=False, default=None, repr=False)

    def __post_init__(self) -> None:
        self.projection = self.space.project(self.source)
        self._history = [HistoryEntry("open", self.projection.lab.copy())]
        self._index = 0
        self._saved_index = 0
        if self.path is None:
            self.path = self.source.path

    # ------------------------------------------------------------------ open
    @classmethod
    def open(
        cls,
        spec: str | os.PathLike[str],
        space: Space | None = None,
    ) -> Material:
        """Open a MERL file or a preset by name."""
        table, name = open_source(spec)
        return cls(source=table, name=name, space=space or load_space())

    # ------------------------------------------------------------ coordinates
    @property
    def lab(self) -> npt.NDArray[np.float64]:
        """Current (L, a, b) per component, shape (5, 3) (a copy)."""
        return self._history[self._index].lab.copy()

    @property
    def x(self) -> npt.NDArray[np.float64]:
        """Current functional input x = L/100, shape (5,)."""
        return self._history[self._index].lab[:, 0] / 100.0

    @property
    def x_source(self) -> npt.NDArray[np.float64]:
        """x of the unedited source."""
        return self.projection.x

    @property
    def edited(self) -> bool:
        """Whether the coordinates differ from the source's."""
        return not np.array_equal(self._history[self._index].lab, self.projection.lab)

    @property
    def dirty(self) -> bool:
        """Whether there are changes since the last save (or open)."""
        return self._index != self._saved_index

    @property
    def residual_weight(self) -> float:
        """Share of the source's residual the current state keeps."""
        return self._residual_weight_at(self.x)

    def _residual_weight_at(self, x: npt.NDArray[np.float64]) -> float:
        if self.residual_override is not None:
            return float(self.residual_override)
        return residual_weight_for(x, self.x_source)

    # ------------------------------------------------------------- attributes
    def attributes_raw(self, x: npt.ArrayLike | None = None) -> dict[str, float]:
        """The released functionals' own values at x (default: current)."""
        functionals, _, nets = _attributes_backend()
        point = self.x if x is None else np.asarray(x, dtype=np.float64)
        values = nets.evaluate(point)
        return {k: float(v) for k, v in zip(functionals.ATTRIBUTES, values, strict=True)}

    def attributes(self, x: npt.ArrayLike | None = None) -> dict[str, float]:
        """Normalised attribute values at x (default: current), on the MERL scale.

        Each is in [0, 1] inside the MERL hull; outside it values beyond [0, 1] are
        real (not clamped).
        """
        functionals, hull, nets = _attributes_backend()
        point = self.x if x is None else np.asarray(x, dtype=np.float64)
        values = hull.load_normalisation().normalise(nets.evaluate(point))
        return {k: float(v) for k, v in zip(functionals.ATTRIBUTES, values, strict=True)}

    def attribute_intervals(self, x: npt.ArrayLike | None = None) -> dict[str, tuple[float, float]]:
        """How sure each value is: the 90 % prediction interval of each attribute at x
        (default: current) for the MOS a new rating study would give, normalised on the
        MERL scale like :meth:`attributes` (:func:`brdfedit.functionals.load_intervals`:
        calibrated out of fold on the study data).

        Raises
        ------
        DatasetError
            If the study data the intervals are calibrated on is missing.
        """
        functionals, hull, nets = _attributes_backend()
        point = self.x if x is None else np.asarray(x, dtype=np.float64)
        raw = nets.evaluate(point)
        width = functionals.load_intervals().half_width
        norm = hull.load_normalisation()
        lo, hi = norm.normalise(raw - width), norm.normalise(raw + width)
        return {
            k: (float(a), float(b)) for k, a, b in zip(functionals.ATTRIBUTES, lo, hi, strict=True)
        }

    # ----------------------------------------------------------------- edits
    def _push(self, label: str, lab: npt.NDArray[np.float64]) -> None:
        del self._history[self._index + 1 :]
        if self._saved_index > self._index:
            self._saved_index = -1  # the saved state is no longer reachable
        self._history.append(HistoryEntry(label, np.array(lab, dtype=np.float64)))
        self._index += 1

    def _locked(self, exclude: Sequence[str] = ()) -> tuple[str, ...]:
        """The locks (sorted) less ``exclude``; an unknown name is an InputError."""
        from .functionals import ATTRIBUTES

        unknown = sorted(k for k in self.locks if k not in ATTRIBUTES)
        if unknown:
            raise InputError(
                f"unknown locked attribute: {unknown[0]} (known: {', '.join(ATTRIBUTES)})"
            )
        return tuple(sorted(k for k in self.locks if k not in exclude))

    def _keep_locks(
        self, x: npt.ArrayLike, what: str, keep: Sequence[str] = ()
    ) -> npt.NDArray[np.float64]:
        """The lock rule for every move that is not an attribute edit: the point nearest
        ``x`` (5,) that keeps the locked attributes (and ``keep``) at their current
        values, within :data:`brdfedit.solver.LOCK_TOL`
        (:meth:`brdfedit.solver.Solver.hold_near`, in the edit hull).

        Raises
        ------
        InputError
            When no nearby point keeps them (``what`` names the move): the material
            is then unchanged.
        """
        point = np.asarray(x, dtype=np.float64).reshape(N_COMPONENTS)
        holds = tuple(dict.fromkeys([*self._locked(), *keep]))
        if not holds:
            return point
        move = self.solver(DEFAULT_GAMUT).hold_near(self.x, point, holds)
        if move.blocked or not move.held:
            worst = max(move.drift, key=lambda k: move.drift[k])
            raise InputError(
                f"{what}: cannot keep {', '.join(holds)} there (the nearest point moves "
                f"{worst} by {move.drift[worst]:.3f}); unlock an attribute or pick elsewhere"
            )
        if move.adjusted:
            log.info(
                "%s: moved %.3g from the request to keep %s",
                what,
                float(np.linalg.norm(move.x - point)),
                ", ".join(holds),
            )
        return move.x

    def _keep_colour(
        self, lab: npt.NDArray[np.float64], goal: npt.NDArray[np.float64]
    ) -> npt.NDArray[np.float64]:
        """``lab`` with its a and b moved so that the albedo's a*, b* are ``goal`` (2,),
        L (and so every attribute) untouched: the rule of :meth:`shift_ab` (the 10 a/b
        shifts fitted together, smallest change), by a few Gauss-Newton steps with a
        finite-difference Jacobian from one batched albedo (11 states)."""
        weight = self._residual_weight_at(lab[:, 0] / 100.0)
        step = 1e-3
        u = np.zeros(2 * N_COMPONENTS)

        def colours(vs: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
            labs = np.repeat(lab[None], len(vs), axis=0)
            labs[:, :, 1:] += vs.reshape(len(vs), N_COMPONENTS, 2)
            with np.errstate(over="ignore", invalid="ignore"):
                albedo = self.space.albedo(labs, self.projection, weight)
            return np.asarray(srgb_to_cielab(albedo))[:, 1:]

        for _ in range(KEEP_COLOUR_STEPS):
            probes = np.vstack([u, u + step * np.eye(2 * N_COMPONENTS)])
            ab = colours(probes)
            r = ab[0] - goal
            if not np.all(np.isfinite(ab)) or float(np.max(np.abs(r))) <= KEEP_COLOUR_TOL:
                break
            jac = (ab[1:] - ab[0]).T / step  # (2, 10)
            # The smallest shift removing the error (damped minimum norm).
            du = -jac.T @ np.linalg.solve(jac @ jac.T + _COLOUR_PENALTY * np.eye(2), r)
            u = u + du
        out = lab.copy()
        out[:, 1:] += u.reshape(N_COMPONENTS, 2)
        return out

    def edit(
        self,
        targets: Mapping[str, float],
        hold: Sequence[str] = (),
        relative: bool = False,
        gamut: str = DEFAULT_GAMUT,
        others: str = "free",
        colour: str = "follow",
    ) -> EditResult:
        """Set attributes to normalised targets, staying inside the edit hull.

        Parameters
        ----------
        targets
            Attribute key → normalised target (or a change of the current value when
            ``relative``). Targets must lie in [0, 1] or, with ``gamut="own"``, in the
            attribute's :meth:`reachable_ranges`.
        hold
            Attributes kept at their current values (the :attr:`locks` are held too,
            except one that is itself a target).
        relative
            Interpret targets as deltas.
        gamut
            ``"own"`` (default): move inside :attr:`edit_hull`, the MERL hull plus this
            material's source point; a material outside the MERL hull moves locally
            from where it is, at most :data:`brdfedit.solver.TRUST_PER_UNIT` times the
            requested change in x (it stops short otherwise, ``stopped_local``).
            ``"merl"``: move inside the MERL hull only; a start outside it is first
            moved to its nearest point (the message says so).
        others
            ``"free"`` (default): the other attributes move as the space's correlations
            make them; ``"still"``: as little as the space allows
            (:meth:`brdfedit.solver.Solver.solve`). :attr:`EditResult.others_moved`
            says what the edit cost them either way.
        colour
            ``"follow"`` (default): the coordinates' a and b are left, so the albedo's
            colour follows the lightness change; ``"keep"``: a and b are refitted so
            that the albedo's a*, b* stay as they were (:meth:`shift_ab`'s rule), to
            :data:`KEEP_COLOUR_TOL`. The attributes depend on L only: unchanged.

        Raises
        ------
        InputError
            Unknown attribute, gamut, ``others`` or ``colour``, target out of range, an
            attribute both set and held.
        """
        if colour not in COLOUR_MODES:
            raise InputError(
                f"unknown colour mode {colour!r}; choose from {', '.join(COLOUR_MODES)}"
            )
        if gamut not in GAMUTS:
            raise InputError(f"unknown gamut {gamut!r}; choose from {', '.join(GAMUTS)}")
        goal = dict(targets)
        if relative:
            current = self.attributes()
            unknown = [k for k in goal if k not in current]
            if unknown:
                raise InputError(f"unknown attribute: {unknown[0]} (known: {', '.join(current)})")
            goal = {k: current[k] + v for k, v in goal.items()}
        if not goal:
            return EditResult({}, {}, True, 0.0, "", gamut=gamut)
        goals: dict[str | int, float] = {k: v for k, v in goal.items()}
        holds = tuple(dict.fromkeys([*hold, *self._locked(exclude=tuple(goal))]))
        before = self.attributes() if goal else {}
        result = self.solver(gamut).solve(self.x, goals, hold=holds, others=others)
        lab = self.lab
        lab[:, 0] = 100.0 * np.asarray(result.x, dtype=np.float64)
        delta_e: float | None = None
        if colour == "keep" and not np.array_equal(lab[:, 0], self.lab[:, 0]):
            goal_ab = self.colour()[1:]
            lab = self._keep_colour(lab, goal_ab)
            delta_e = float(np.hypot(*(self.colour(lab)[1:] - goal_ab)))
        # What happened, not only what was asked: "glossy 0.321 → 0.553, target 0.500".
        label = "; ".join(
            f"{k} {before[k]:.3f} → {result.achieved[k]:.3f}, target {v:.3f}"
            for k, v in goal.items()
        )
        if holds:
            label += f" (holding {', '.join(holds)})"
        if others != "free":
            label += f" [others {others}]"
        if gamut != DEFAULT_GAMUT:
            label += f" [{gamut} gamut]"
        self._push(label, lab)
        return EditResult(
            reached=dict(result.reached),
            achieved={k: float(v) for k, v in result.achieved.items()},
            inside_hull=bool(result.inside_hull),
            solve_ms=float(result.solve_ms),
            message=str(result.message),
            start_clamped=bool(result.start_clamped),
            gamut=gamut,
            stopped_local=bool(getattr(result, "stopped_local", False)),
            others=others,
            others_moved=dict(getattr(result, "others_moved", {})),
            held=holds,
            colour=colour,
            colour_delta_e=delta_e,
        )

    def edit_carried(
        self,
        targets: Mapping[str, float],
        hold: Sequence[str] = (),
        gamut: str = DEFAULT_GAMUT,
        what: str = "this edit",
        tries: int = CARRY_TRIES,
        tol: float = CARRY_TOL,
        others: str = "free",
        colour: str = "follow",
    ) -> EditResult:
        """:meth:`edit` to absolute ``targets``, such that the saved file carries them.

        The table a state saves reads back a little away from the state (values
        clamped at 0, the residual kept, the projection's damping), so a target the
        state reaches can read back off it. Each target the solver reaches is checked
        on the read-back (:meth:`readback_lab`); one off by more than :data:`CARRY_TOL`
        is aimed again by its miss (the edit re-solved from the same start), up to
        ``tries`` solves (default :data:`CARRY_TRIES`; ``tol`` default
        :data:`CARRY_TOL`; ``others`` and ``colour`` as :meth:`edit`'s). The state then
        promises those targets (:meth:`check_readback`
        holds the save to them, not to the state's own values).

        Returns
        -------
        EditResult
            ``achieved`` and ``reached`` as read back from the table the state saves
            (``reached``: within :data:`CARRY_TOL` of the target); the rest as
            :meth:`edit`'s.

        Raises
        ------
        InputError
            As :meth:`edit`; and when the saved file cannot carry a target the solver
            reached (the edit is then taken back): the message names the nearest value
            of it a saved file was seen to carry.
        """
        goal = {k: float(v) for k, v in targets.items()}
        result = self.edit(goal, hold=hold, gamut=gamut, others=others, colour=colour)
        asked = [k for k in goal if result.reached.get(k)]
        aim = dict(goal)
        best: dict[str, float] = {}
        got: dict[str, float] = {}
        solver = self.solver(gamut)
        for attempt in range(max(int(tries), 1)):
            back = self.readback_lab()
            if not np.all(np.isfinite(back)):
                self._drop_current()
                raise InputError(f"{what}: too much for this material (its table would overflow)")
            got = self.attributes(back[:, 0] / 100.0)
            for k in asked:
                if k not in best or abs(got[k] - goal[k]) < abs(best[k] - goal[k]):
                    best[k] = got[k]
            misses = {k: goal[k] - got[k] for k in asked if abs(got[k] - goal[k]) > tol}
            if not misses:
                self.check_readback(self.lab, what, want={k: goal[k] for k in asked})
                return replace(
                    result,
                    achieved={k: got[k] for k in result.achieved},
                    reached={k: abs(got[k] - goal[k]) <= tol for k in goal},
                )
            if attempt == max(int(tries), 1) - 1:
                break
            for k, miss in misses.items():
                new = aim[k] + miss
                lo, hi = (0.0, 1.0) if 0.0 <= new <= 1.0 else solver.target_range(k)
                aim[k] = min(max(new, lo), hi)
            log.info("%s: the saved file would miss %s; aiming at %s", what, misses, aim)
            self._drop_current()
            result = self.edit(aim, hold=hold, gamut=gamut, others=others, colour=colour)
            if not all(result.reached.get(k) for k in asked):
                break  # the aim left what the hull allows: no closer carried value
        self._drop_current()
        worst = max(asked, key=lambda k: abs(best[k] - goal[k]))
        raise InputError(
            f"{what}: the saved file cannot carry {worst} = {goal[worst]:.3f} (this material's "
            f"table reads it back as {got.get(worst, best[worst]):.3f}); the nearest value it "
            f"can carry here is {worst} = {best[worst]:.3f}"
        )

    def _drop_current(self) -> None:
        """Take back the current (last) history entry: an edit that is refused."""
        del self._history[self._index :]
        self._index -= 1
        if self._saved_index > self._index:
            self._saved_index = -1

    # ----------------------------------------------------------------- gamut
    def solver(self, gamut: str = DEFAULT_GAMUT) -> Any:
        """The :class:`brdfedit.solver.Solver` edits in ``gamut`` use (cached).

        ``"merl"`` and any material inside the MERL hull share the default solver;
        a material outside gets one over its :attr:`edit_hull`, which accepts targets
        within :meth:`reachable_ranges` (widened to [0, 1]; see :meth:`Solver.check_target`).
        """
        from . import solver as solver_module

        if gamut not in GAMUTS:
            raise InputError(f"unknown gamut {gamut!r}; choose from {', '.join(GAMUTS)}")
        from . import hull

        default = solver_module.default_solver()
        if gamut == "merl" or self.edit_hull is hull.load_hull():
            return default
        if self._own_solver is None:
            self._own_solver = solver_module.Solver(
                self.edit_hull,
                default.functionals,
                default.normalisation,
                default.tol,
                # Asked only for a target outside [0, 1]: the ranges cost a few hundred
                # ms, too much for the first drag of a slider.
                target_bounds=self._own_target_bounds,
                # Edits from outside the MERL gamut never jump (issue 8): each moves at
                # most as far as the same edit typically moves an in-hull preset.
                trust_per_unit=solver_module.TRUST_PER_UNIT,
                target_note="what this material's edit hull reaches",
            )
        return self._own_solver

    def _own_target_bounds(self) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
        """The targets an edit in :attr:`edit_hull` accepts: :meth:`reachable_ranges`
        widened to [0, 1] (the solver asks only for a target outside [0, 1])."""
        reach = self.reachable_ranges()
        names = tuple(reach)
        lo = np.array([min(reach[k][0], 0.0) for k in names])
        hi = np.array([max(reach[k][1], 1.0) for k in names])
        return lo, hi

    @property
    def edit_hull(self) -> Any:
        """The hull edits of this material move in (a :class:`brdfedit.hull.Hull`).

        ``conv(MERL points ∪ {x_source})``: the MERL hull itself when the source lies
        inside it, else that hull with the source as one more vertex (cached).
        """
        if self._edit_hull is None:
            from . import gamut, hull

            self._edit_hull = gamut.edit_hull_for(self.x_source, hull.load_hull())
            if self._edit_hull is not hull.load_hull():
                log.info(
                    "%s lies outside the MERL gamut (by %.4g in x): edit hull of %d facets",
                    self.name,
                    self.gamut_distance,
                    self._edit_hull.n_facets,
                )
        return self._edit_hull

    @property
    def gamut_distance(self) -> float:
        """Distance in x = L/100 from the source point to the MERL hull; 0.0 inside."""
        if self._source_distance is None:
            from . import gamut, hull

            self._source_distance = gamut.distance_to_hull(hull.load_hull(), self.x_source)
        return self._source_distance

    @property
    def outside_merl_gamut(self) -> bool:
        """Whether the source point lies outside the MERL hull (by more than
        :data:`brdfedit.gamut.OUTSIDE_TOL`, the re-projection noise of a saved file)."""
        return self.gamut_distance > OUTSIDE_TOL

    def distance_to_merl_gamut(self, x: npt.ArrayLike | None = None) -> float:
        """Distance in x from ``x`` (default: the current state) to the MERL hull."""
        from . import gamut, hull

        point = self.x if x is None else np.asarray(x, dtype=np.float64).reshape(N_COMPONENTS)
        key = point.tobytes()
        if self._distance_memo is not None and self._distance_memo[0] == key:
            return self._distance_memo[1]
        value = gamut.distance_to_hull(hull.load_hull(), point)
        self._distance_memo = (key, value)
        return value

    def reachable_ranges(self) -> dict[str, tuple[float, float]]:
        """Normalised (MERL scale) min and max of each attribute over :attr:`edit_hull`.

        (0, 1) for every attribute of a material inside the MERL hull; for one outside,
        the MERL range widened by the extremes found in the extra part of its edit hull
        (so it includes the source's own values); see
        :func:`brdfedit.gamut.reachable_ranges` for the method. Cached per material.
        """
        if self._reach is None:
            from . import gamut, hull, solver

            self._reach = gamut.reachable_ranges(
                self.edit_hull, hull.load_hull(), solver.default_solver()
            )
        return dict(self._reach)

    def bring_into_gamut(self, keep: Sequence[str] | str | None = None) -> GamutResult:
        """Move the current state into the MERL hull, keeping chosen attributes.

        Solves ``min Σ_{k∈keep} (ŷ_k(x) − ŷ_k(x₀))² + λ‖x − x₀‖²`` over the MERL hull
        from the current point x₀ (:func:`brdfedit.gamut.map_into_gamut`).

        Parameters
        ----------
        keep
            ``None`` (or ``"none"``): the geometrically nearest point; ``"all"``: the
            nearest point in attribute space; else attribute names (a sequence or
            ``"a,b"``) to keep.

        Returns
        -------
        GamutResult
            Before/after attributes, the distance moved, which kept attributes are held
            within 0.01 and a message. When the state moves it is a new history entry
            (undoable); a state already inside the MERL hull is left as it is.
        """
        from . import gamut, hull, solver
        from .functionals import ATTRIBUTES

        merl_hull = hull.load_hull()
        default = solver.default_solver()
        start = self.x
        locked = self._locked()
        if locked:
            # The locks are kept as well (softly: the MERL hull may not contain a point
            # that keeps them exactly; the result says which were held within 0.01).
            keep = tuple(dict.fromkeys([*gamut.parse_keep(keep, ATTRIBUTES), *locked]))
        result = gamut.map_into_gamut(start, keep, merl_hull, default)
        if result.moved:
            kept = gamut.parse_keep(keep, tuple(result.before))
            lab, _ = self._aim_inside(result.x, merl_hull)
            # The result describes what the saved file reads (the exact projection of
            # the table save() writes), not the state: the state promises nothing but a
            # finite table, and its report is that read-back.
            rho = self.check_readback(lab, "the mapped state", want={})
            table = self.space.table_from_entries(rho, self.projection, carry=self.source)
            back = self.space.project(table).lab[:, 0] / 100.0
            result = replace(
                gamut.result_at(back, start, result.before, kept, default),
                readback_distance=gamut.distance_to_hull(merl_hull, back),
            )
            held = [k for k in kept if result.kept[k]]
            missed = [k for k in kept if not result.kept[k]]
            if not kept:
                label = "into the MERL gamut (nearest point)"
            elif not missed:
                label = f"into the MERL gamut (kept {'all' if len(kept) > 3 else ', '.join(held)})"
            else:
                label = (
                    f"into the MERL gamut (kept {', '.join(held) or 'none'}; "
                    f"not kept {', '.join(missed)})"
                )
            self._push(label, lab)
        else:
            # Inside already: the saved file reads back where the source was read.
            result = replace(result, readback_distance=self.distance_to_merl_gamut())
        return result

    def _aim_inside(
        self, x: npt.NDArray[np.float64], merl_hull: Hull
    ) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
        """Coordinates at or inside ``x`` (5,), a point of the MERL hull, whose saved
        table also reads back inside the hull; and that read-back point.

        A saved table reads back a little away from its coordinates (values clamped at
        0, the residual kept), which for a point on the hull's boundary can be outwards:
        the file would re-open outside the MERL gamut. The state then moves inwards by
        the read-back's distance outside, until the read-back is inside (within
        :data:`GAMUT_READBACK_MARGIN`); the state stays
        as truthful as any other (:meth:`check_readback` holds it to its read-back).
        """
        from . import gamut

        lab = self.lab
        aim = np.array(x, dtype=np.float64)
        lab[:, 0] = 100.0 * aim
        back = aim
        # First the correction the read-back needs, applied to the aim (the drift
        # varies slowly with it); then, should that not do, further in towards the
        # hull's centre in doubling steps, which ends inside (at the centre at worst).
        for attempt in range(GAMUT_READBACK_TRIES + 12):
            back = self.readback_lab(lab)[:, 0] / 100.0
            finite = bool(np.all(np.isfinite(back)))
            if finite and gamut.distance_to_hull(merl_hull, back) <= GAMUT_READBACK_MARGIN:
                break
            if finite and attempt < GAMUT_READBACK_TRIES:
                aim = merl_hull.project(aim + (merl_hull.project(back) - back))
                aim = merl_hull.nudge(aim, GAMUT_INWARD_NUDGE)
            else:
                step = GAMUT_INWARD_STEP * 2.0 ** max(attempt - GAMUT_READBACK_TRIES, 0)
                aim = merl_hull.nudge(aim, min(step, 1.0))
            lab[:, 0] = 100.0 * aim
        shift = float(np.linalg.norm(aim - x))
        outside = gamut.distance_to_hull(merl_hull, back) if np.all(np.isfinite(back)) else 0.0
        if outside > gamut.OUTSIDE_TOL:
            log.warning(
                "%s: the mapped state reads back %.2g outside the MERL gamut", self.name, outside
            )
        elif shift > 0.0:
            log.info(
                "%s: moved %.2g further in, to read back inside the MERL gamut", self.name, shift
            )
        return lab, back

    def jump_to(self, x: npt.ArrayLike, label: str = "jump", keep: Sequence[str] = ()) -> bool:
        """Move to a point x (5,); a point outside the edit hull is moved to its nearest.

        The locked attributes (and ``keep``) keep their values: the point becomes the
        nearest one that keeps them (:meth:`_keep_locks`).

        Returns
        -------
        bool
            Whether x was inside :attr:`edit_hull`.

        Raises
        ------
        InputError
            For a point that is not finite, or when no point near it keeps the locks.
        """
        point = np.asarray(x, dtype=np.float64).reshape(N_COMPONENTS)
        if not np.all(np.isfinite(point)):
            raise InputError(f"jump target must be finite, found {point}")
        h = self.edit_hull
        inside = bool(h.contains(point))
        if not inside:
            point = h.project(point)
        point = self._keep_locks(point, label, keep)
        lab = self.lab
        lab[:, 0] = 100.0 * point
        self._push(label, lab)
        return inside

    def set_lab(
        self, lab: npt.ArrayLike, label: str = "set coordinates", keep: Sequence[str] = ()
    ) -> None:
        """Set all coordinates directly (shape (5, 3)); no hull check.

        When the lightness changes, the locked attributes (and ``keep``) keep their
        values: L becomes the nearest point that keeps them (:meth:`_keep_locks`; a
        sweep step or a contour walk solved with the same locks is left as it is).

        Raises
        ------
        InputError
            For coordinates that are not a finite (5, 3) array, or when no point near
            them keeps the locks.
        """
        arr = np.array(lab, dtype=np.float64)
        if arr.shape != (N_COMPONENTS, 3) or not np.all(np.isfinite(arr)):
            raise InputError(
                f"coordinates must be a finite ({N_COMPONENTS}, 3) array, found {arr.shape}"
            )
        if (self.locks or keep) and not np.array_equal(arr[:, 0], self.lab[:, 0]):
            arr[:, 0] = 100.0 * self._keep_locks(arr[:, 0] / 100.0, label, keep)
        self._push(label, arr)

    def albedo(self, lab: npt.ArrayLike | None = None) -> npt.NDArray[np.float64]:
        """Cosine-weighted mean reflectance per channel, linear RGB (see :meth:`Space.albedo`)."""
        coords = self._history[self._index].lab if lab is None else np.asarray(lab, float)
        weight = self._residual_weight_at(coords[:, 0] / 100.0)
        # The colour and the swatch of one state both need it (≈18 ms on 2 cores): the
        # last result is kept, keyed by the exact coordinates and residual weight.
        key = (coords.tobytes(), coords.shape, float(weight))
        memo = self._albedo_memo
        if memo is not None and memo[0] == key:
            return memo[1].copy()
        value = self.space.albedo(coords, self.projection, weight)
        self._albedo_memo = (key, value.copy())
        return value

    def colour(self, lab: npt.ArrayLike | None = None) -> npt.NDArray[np.float64]:
        """CIE L*a*b* (D65) of the albedo: the material's colour as the a/b controls see it.

        The albedo is linear sRGB; XYZ and L*a*b* come from colour-science.
        """
        return srgb_to_cielab(self.albedo(lab))

    def swatch_srgb(self) -> tuple[float, float, float]:
        """The albedo as a display sRGB colour in [0, 1] (for a swatch; colour-science's
        sRGB encoding)."""
        encoded = encode_srgb(self.albedo())
        return float(encoded[0]), float(encoded[1]), float(encoded[2])

    def shift_ab(self, da: float, db: float, tolerance: float = 0.05) -> tuple[float, float]:
        """Move the material's colour by (Δa*, Δb*) in CIELab, lightness and attributes kept.

        Positive Δa reddens, negative greens; positive Δb yellows, negative blues. The
        colour is that of :meth:`colour` (the albedo). The coordinates' own a and b do
        not map to it with one fixed sign (components with negative L flip it), so the
        a and b shifts of the five components are fitted together by least squares to
        the requested colour change, with a small penalty that picks the smallest
        shift; L (and so every attribute) is untouched.

        Returns
        -------
        (float, float)
            The change of (a*, b*) achieved (equal to the request within ``tolerance``
            unless the material cannot take that much colour).

        Raises
        ------
        InputError
            If a shift is not finite or beyond :data:`MAX_AB_SHIFT`, or the table cannot
            take it (see :meth:`check_readback`); the material is then unchanged.
        """
        if not (np.isfinite(da) and np.isfinite(db)):
            raise InputError(f"colour shift must be finite, found ({da}, {db})")
        if max(abs(da), abs(db)) > MAX_AB_SHIFT:
            raise InputError(
                f"colour shift ({da:g}, {db:g}) is beyond ±{MAX_AB_SHIFT:g} in a* and b*"
            )
        from scipy.optimize import least_squares

        base = self._history[self._index].lab
        start = self.colour(base)[1:]
        goal = start + np.array([da, db])

        def shifted(v: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
            lab = base.copy()
            lab[:, 1:] += v.reshape(N_COMPONENTS, 2)
            return lab

        # Each component's a and b move the colour with their own sign and strength
        # (components with negative L flip it), so the 10 shifts are fitted together:
        # the colour error, plus a small penalty that picks the smallest change.
        penalty = np.sqrt(_COLOUR_PENALTY)

        def residual(v: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
            return np.concatenate([self.colour(shifted(v))[1:] - goal, penalty * v])

        u = np.zeros(2 * N_COMPONENTS)
        if float(np.max(np.abs(start - goal))) > tolerance:
            # Far shifts overflow the exponential mapping on the way; the fit copes.
            with np.errstate(over="ignore", invalid="ignore"):
                fit = least_squares(
                    residual,
                    u,
                    diff_step=1e-4,
                    x_scale=10.0,
                    xtol=1e-12,
                    ftol=1e-12,
                    max_nfev=50,
                )
            u = fit.x
        lab_new = shifted(u)
        self.check_readback(lab_new, f"colour shift ({da:g}, {db:g})")
        current = self.colour(lab_new)[1:]
        self._push(f"colour a*{da:+.1f} b*{db:+.1f}", lab_new)
        achieved = current - start
        return float(achieved[0]), float(achieved[1])

    def set_chroma(self, scale: float) -> float:
        """Scale the colourfulness: the albedo's chroma C* becomes ``scale`` times its
        value (as far as the material allows).

        0 makes the material grey: every component's a and b are 0, so the table's
        channels are equal. 1 leaves it. Otherwise the a and b of every component are
        multiplied by one factor t, found by a bracketed root search (Brent) of
        t ↦ C*(t)/C*(1) − ``scale`` (t = ``scale`` alone scales C* by another factor:
        the table is exponential in the coordinates): on [0, 1] for a scale below 1,
        above 1 on a bracket found by doubling t. C* at t = 0 is not quite 0: the
        source's residual, which colour edits keep, has a little colour of its own
        (about 1 % of C* on the presets); scales below the greyest C* found on [0, 1]
        move t on to 0 along a straight path, so the result reaches a = b = 0
        continuously, and the factor returned says what C* became. L (and so every
        attribute) is untouched; the hue and the albedo's L* can move a little (a few
        degrees and units at 2×).

        Returns
        -------
        float
            The factor by which C* changed (1 for a material without colour).

        Raises
        ------
        InputError
            If the scale is negative or not finite, or beyond what the material's
            colour reaches or its saved file carries (:meth:`check_readback`); the
            message names that maximum, found by search. The material is then unchanged.
        """
        if not np.isfinite(scale) or scale < 0:
            raise InputError(f"chroma scale must be a finite number >= 0, found {scale}")
        base = self._history[self._index].lab
        start = self.colour(base)
        chroma = float(np.hypot(start[1], start[2]))

        def scaled(t: float) -> npt.NDArray[np.float64]:
            lab = base.copy()
            lab[:, 1:] *= t
            return lab

        def factor(t: float) -> float:
            with np.errstate(over="ignore", invalid="ignore"):
                c = self.colour(scaled(t))
            value = float(np.hypot(c[1], c[2])) / chroma
            return value if np.isfinite(value) else float("inf")

        what = f"chroma scale {scale:g}"
        t = float(scale)
        coloured = chroma > _MIN_CHROMA
        if coloured and scale not in (0.0, 1.0):
            t = self._chroma_factor(scale, factor, what)
            log.info("chroma x%g: a and b scaled by %.6g (C* x%.6g)", scale, t, factor(t))
        elif coloured and scale == 0.0:
            t = 0.0
        lab = scaled(t)
        try:
            self.check_readback(lab, what)
        except InputError as exc:
            if not coloured:
                raise
            carried = self._chroma_carried(t, scaled)
            raise InputError(
                f"{exc}; the nearest scale this material's saved file carries here is "
                f"C* x{factor(carried):.4g}"
            ) from None
        self._push(f"chroma x{scale:.2f}", lab)
        return 1.0 if not coloured else factor(t)

    @staticmethod
    def _chroma_factor(scale: float, factor: Callable[[float], float], what: str) -> float:
        """The a, b factor t with ``factor(t) == scale`` (relative 1e-10), by Brent's
        method on a bracket; refuses a scale beyond the largest factor, which a
        bounded search finds (the peak of t ↦ factor(t), or where it overflows)."""
        from scipy.optimize import brentq, minimize_scalar

        if scale < 1.0:
            lo, hi = 0.0, 1.0
            f_zero = factor(0.0)
            if scale < f_zero:
                # a = b = 0 leaves the colour of the source's residual (its detail
                # beyond the 5 components, kept by colour edits): C*(0) is a little
                # above 0. Below it, the greyest t in [0, 1] (by a bounded search),
                # and below that's factor a straight path from there to t = 0, so
                # that the result moves continuously to a = b = 0 as the scale does.
                found = minimize_scalar(
                    factor, bounds=(0.0, 1.0), method="bounded", options={"xatol": 1e-9}
                )
                t_min, f_min = float(found.x), float(found.fun)
                if f_min >= f_zero:
                    t_min, f_min = 0.0, f_zero
                if scale <= f_min:
                    log.info(
                        "%s: C* x%.4g is as grey as this material gets (its residual's "
                        "own colour); a and b scaled by %.4g",
                        what,
                        f_min,
                        t_min * scale / f_min,
                    )
                    return t_min * scale / f_min
                lo = t_min
        else:
            lo, hi, f_lo = 1.0, 2.0, 1.0
            while True:
                f_hi = factor(hi)
                if np.isfinite(f_hi) and f_hi >= scale:
                    break
                if not np.isfinite(f_hi) or f_hi <= f_lo or hi > 2.0**60:
                    # Past the peak (or the float range): the largest factor lies in
                    # [lo / 2, hi]; search it there.
                    found = minimize_scalar(
                        lambda v: -factor(v) if np.isfinite(factor(v)) else 0.0,
                        bounds=(max(lo / 2.0, 1.0), hi),
                        method="bounded",
                        options={"xatol": 1e-6 * hi},
                    )
                    peak = max(f_lo, -float(found.fun))
                    raise InputError(
                        f"{what}: too much for this material: its colour reaches C* "
                        f"x{peak:.4g} at most (the largest found by search)"
                    )
                lo, f_lo, hi = hi, f_hi, 2.0 * hi
        return float(
            brentq(lambda v: factor(v) - scale, lo, hi, xtol=1e-14, rtol=1e-12, maxiter=200)
        )

    def _chroma_carried(
        self, t_bad: float, scaled: Callable[[float], npt.NDArray[np.float64]]
    ) -> float:
        """The a, b factor nearest ``t_bad`` whose saved file carries the state (by
        bisection towards t = 1, the current state), to 1e-3 relative."""
        good, bad = 1.0, float(t_bad)
        for _ in range(12):
            if abs(bad - good) <= 1e-3 * max(abs(good), 1e-3):
                break
            mid = 0.5 * (good + bad)
            try:
                self.check_readback(scaled(mid), "chroma search")
            except InputError:
                bad = mid
            else:
                good = mid
        return good

    def _entries(self, coords: npt.NDArray[np.float64]) -> tuple[object, npt.NDArray[np.float64]]:
        """(key, ρ): the physical values (3, n) the saved table holds on the space's
        entries at ``coords`` (with their residual weight), and the key that fixes them."""
        weight = self._residual_weight_at(coords[:, 0] / 100.0)
        key = (coords.tobytes(), coords.shape, float(weight))
        memo = self._checked_memo
        if memo is not None and memo[0] == key:
            return key, memo[1]
        with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
            rho = self.space.reconstruct_entries(coords, self.projection, weight)
        return key, rho

    def _readback_of(
        self, coords: npt.NDArray[np.float64], rho: npt.NDArray[np.float64]
    ) -> npt.NDArray[np.float64]:
        with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
            stored = rho / merl.SCALE[:, None]
            if not np.all(np.isfinite(stored)):
                return np.full_like(coords, np.nan)
            alpha, _ = self.space.project_alpha(rho, self.projection.valid)
            return np.asarray(self.space.alpha_to_lab(alpha), dtype=np.float64)

    def readback_lab(self, lab: npt.ArrayLike | None = None) -> npt.NDArray[np.float64]:
        """The (L, a, b) that reading the saved table at ``lab`` would give (5, 3).

        The table :meth:`to_merl` writes is what :meth:`Space.project` reads back; this
        does the same on the space's entries only (no full table): reconstruct, then
        project with the source's valid entries. NaN where the table would not be finite.
        """
        coords = self._history[self._index].lab if lab is None else np.asarray(lab, float)
        return self._readback_of(coords, self._entries(coords)[1])

    def check_readback(
        self, lab: npt.ArrayLike, what: str, want: Mapping[str, float] | None = None
    ) -> npt.NDArray[np.float64]:
        """Refuse coordinates whose saved table would not carry what they promise.

        Colour coordinates far from the source push table values past 0 (clamped) or
        past the float range; the file would then describe another material. By default
        a state promises every attribute as its own (a colour edit changes none);
        ``want`` narrows the promise to those attribute values (an edit's targets, see
        :meth:`edit_carried`; ``{}``: only a finite table, for a gamut mapping whose
        report is its read-back), remembered for these coordinates so that
        :meth:`save` holds them to the same promise.

        Returns
        -------
        ndarray
            The table's physical values on the space's entries (3, n), float64. The
            last coordinates that passed are remembered with them, so that saving a
            state a colour edit already checked neither checks nor reconstructs it again.

        Raises
        ------
        InputError
            If an attribute of the promise reads back further than
            :data:`READBACK_ATTRIBUTE_TOL` from it, or the table would overflow.
        """
        coords = np.asarray(lab, dtype=np.float64)
        key, rho = self._entries(coords)
        promise = self._promises.get(key) if want is None else dict(want)
        memo = self._checked_memo
        if memo is not None and memo[0] == key and promise == self._promises.get(key):
            return rho  # these very coordinates and weight passed already
        back = self._readback_of(coords, rho)
        log.info("%s: the saved table would read back with L %s", what, np.round(back[:, 0], 3))
        if not np.all(np.isfinite(back)):
            raise InputError(f"{what}: too much for this material (its table would overflow)")
        try:
            expected = self.attributes(coords[:, 0] / 100.0) if promise is None else promise
            got = self.attributes(back[:, 0] / 100.0) if expected else {}
        except (ImportError, AttributeError) as exc:
            log.info("read-back check of %s on finiteness only: %s", what, exc)
            expected = got = {}
        worst = max(expected, key=lambda k: abs(got[k] - expected[k]), default=None)
        if worst is not None and abs(got[worst] - expected[worst]) > READBACK_ATTRIBUTE_TOL:
            raise InputError(
                f"{what}: too much for this material: the saved file would read {worst} "
                f"{got[worst]:.3f} instead of {expected[worst]:.3f}"
            )
        rho.setflags(write=False)  # kept and shared: the saved table is built from it
        self._checked_memo = (key, rho)
        if promise is not None:
            self._promises[key] = promise
        return rho

    def reset(self) -> None:
        """Go back to the source's coordinates (as a new history entry)."""
        self._push("reset", self.projection.lab)

    # --------------------------------------------------------------- history
    @property
    def history(self) -> list[HistoryEntry]:
        """All states, oldest first (the current one is ``history[history_index]``)."""
        return list(self._history)

    @property
    def history_index(self) -> int:
        """Index of the current state in :attr:`history`."""
        return self._index

    @property
    def can_undo(self) -> bool:
        """Whether there is a state before the current one."""
        return self._index > 0

    @property
    def can_redo(self) -> bool:
        """Whether an undone state can be restored."""
        return self._index < len(self._history) - 1

    def undo(self) -> bool:
        """Step back one state; returns whether it moved."""
        if not self.can_undo:
            return False
        self._index -= 1
        return True

    def redo(self) -> bool:
        """Step forward one state; returns whether it moved."""
        if not self.can_redo:
            return False
        self._index += 1
        return True

    def goto(self, index: int) -> None:
        """Make history entry ``index`` current."""
        if not 0 <= index < len(self._history):
            raise InputError(
                f"history index must be in [0, {len(self._history) - 1}], found {index}"
            )
        self._index = index

    def history_dict(self) -> dict[str, Any]:
        """The history as plain data (for autosave)."""
        return {
            "name": self.name,
            "path": os.fspath(self.path) if self.path else None,
            "index": self._index,
            "entries": [{"label": e.label, "lab": e.lab.tolist()} for e in self._history],
        }

    def restore_history(self, data: Mapping[str, Any]) -> None:
        """Restore a history saved by :meth:`history_dict` (e.g. after a crash)."""
        try:
            entries = [
                HistoryEntry(str(e["label"]), np.asarray(e["lab"], dtype=np.float64))
                for e in data["entries"]
            ]
            index = int(data["index"])
        except (KeyError, TypeError, ValueError) as exc:
            raise InputError(f"history data is malformed: {exc}") from None
        if not entries or not 0 <= index < len(entries):
            raise InputError(f"history index {index} out of range for {len(entries)} entries")
        if any(e.lab.shape != (N_COMPONENTS, 3) or not np.all(np.isfinite(e.lab)) for e in entries):
            raise InputError(
                f"history data is malformed: coordinates must be finite ({N_COMPONENTS}, 3)"
            )
        self._history = entries
        self._index = index
        self._saved_index = -1

    # ---------------------------------------------------------------- tables
    def to_merl(self) -> merl.MerlBRDF:
        """The current material as a full MERL table (float64).

        An unedited material gives back its source's values exactly; an edited one is
        reconstructed relative to the source, keeping :attr:`residual_weight` of its
        residual. Entries the source did not measure stay unmeasured; entries outside
        the space's mask are carried over from the source.
        """
        if not self.edited:
            return merl.MerlBRDF(stored=self.source.stored.copy())
        return self.space.reconstruct(
            self._history[self._index].lab,
            self.projection,
            self.residual_weight,
            carry=self.source,
        )

    def rgb_table(self, out: npt.NDArray[np.float32] | None = None) -> npt.NDArray[np.float32]:
        """The current physical table for display, float32 (3, 90, 90, 180).

        Uses the fast float32 reconstructor; unmeasured entries hold the 5-component
        estimate, so a renderer can use the table without filling holes.
        """
        fast = self._fast()
        return fast.table(self._history[self._index].lab, self.residual_weight, out=out)

    def _fast(self) -> FastReconstructor:
        if self._fast_rec is None:
            self._fast_rec = self.space.fast_reconstructor(self.projection, self.source)
        return self._fast_rec

    # ------------------------------------------------------------------ save
    def save(
        self,
        path: str | os.PathLike[str],
        overwrite: bool = False,
        progress: Callable[[float], None] | None = None,
    ) -> Path:
        """Write the current material as a MERL binary (atomically).

        An edited state is first checked to carry what it promises
        (:meth:`check_readback`). What re-opening the file reads is then
        :attr:`last_save` (the written table's own projection, exactly what ``brdfedit
        info FILE`` reads); :meth:`saved_info` reports it.

        Raises
        ------
        InputError
            If ``path`` exists and ``overwrite`` is False, is not a regular file, is the
            source file, or cannot be written (see :func:`brdfedit.fileio.check_target`).
        """
        target = fileio.check_target(path, overwrite, inputs=[self.source.path])
        table = self.saved_table()
        if progress is not None:
            progress(0.4)
        written = merl.write(target, table, overwrite=overwrite, inputs=[self.source.path])
        if progress is not None:
            progress(0.7)
        # An unedited state writes the source's own values: they project as the source
        # did (the projection is deterministic); an edited one is projected here.
        back = self.space.project(table).lab if self.edited else self.projection.lab.copy()
        self._last_save = SavedState(Path(written), self._index, self.lab, back, int(table.n_valid))
        if progress is not None:
            progress(1.0)
        self._saved_index = self._index
        self.path = Path(path)
        return written

    def saved_table(self) -> merl.MerlBRDF:
        """The table :meth:`save` writes for the current state (float64).

        An edited state is checked first (:meth:`check_readback`); the checked values
        are the table's, reconstructed once (or not at all when an edit already checked
        this state). An unedited one is the source's values.

        Raises
        ------
        InputError
            If the state's table cannot carry what the state promises.
        """
        if not self.edited:
            return self.to_merl()
        rho = self.check_readback(self._history[self._index].lab, "this state")
        return self.space.table_from_entries(rho, self.projection, carry=self.source)

    @property
    def last_save(self) -> SavedState | None:
        """What the last :meth:`save` wrote and what re-opening it reads (None before)."""
        return self._last_save

    def saved_info(self) -> dict[str, Any]:
        """:meth:`info` of the file the last :meth:`save` wrote, as re-opening it reads
        it: coordinates, attributes and gamut distance of the written table's projection
        (equal to ``brdfedit info FILE --json``'s, to rounding of the last digit).

        Raises
        ------
        InputError
            If nothing was saved yet.
        """
        if self._last_save is None:
            raise InputError(f"{self.name}: not saved yet")
        out = self.info_at(self._last_save.readback)
        out["valid_entries"] = self._last_save.valid_entries
        return out

    def info(self) -> dict[str, Any]:
        """Summary of the current state, as printed by ``brdfedit info --json``."""
        return self.info_at(self._history[self._index].lab)

    def info_at(self, lab: npt.ArrayLike) -> dict[str, Any]:
        """:meth:`info` at coordinates ``lab`` (5, 3): L, a, b, attributes, gamut distance."""
        lab = np.asarray(lab, dtype=np.float64).reshape(N_COMPONENTS, 3)
        x = lab[:, 0] / 100.0
        out: dict[str, Any] = {
            "name": self.name,
            "dimensions": list(merl.SHAPE),
            "valid_entries": int(self.source.n_valid),
            "L": [float(v) for v in lab[:, 0]],
            "a": [float(v) for v in lab[:, 1]],
            "b": [float(v) for v in lab[:, 2]],
        }
        try:
            out["attributes"] = self.attributes(x)
            out["attributes_raw"] = self.attributes_raw(x)
        except (ImportError, AttributeError) as exc:
            log.info("attributes left out of the info: %s", exc)  # models not available
            return out
        try:
            out["attribute_intervals"] = {
                k: [lo, hi] for k, (lo, hi) in self.attribute_intervals(x).items()
            }
            out["interval_level"] = float(_attributes_backend()[0].INTERVAL_LEVEL)
        except (DatasetError, OSError) as exc:
            log.info("attribute intervals left out of the info: %s", exc)
        # Of these coordinates; the source's own distance is the property gamut_distance.
        distance = self.distance_to_merl_gamut(x)
        out["outside_merl_gamut"] = bool(distance > OUTSIDE_TOL)
        out["gamut_distance"] = float(distance)
        return out
