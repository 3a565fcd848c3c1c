"""Choose the residual rule by measurement: image change per small attribute step.

Usage::

    python benchmarks/bench_residual.py [--size 64] [--json OUT.json]

An edit keeps a share w of the source's residual (the detail its 5 components cannot
hold; :func:`brdfedit.material.residual_weight_for`). This script measures, for several
candidate rules w(edit):

1. **Step response.** Each material (in-hull MERL presets and out-of-hull synthetic
   materials, :mod:`brdfedit.synthetic`) is edited from its source to a series of
   targets of one attribute, ±0.025, ±0.05, …, ±0.2 (each edit from the source, as a
   slider drag from the opened state; out-of-hull materials move in their own edit
   hull). Each state is rendered: an orthographic sphere under one directional light,
   linear radiance, nearest-bin lookup of the table (a plain numpy evaluation, exact
   for the table). The image change of step k is mean |I_k − I_{k−1}| / mean I_0 over
   the sphere's pixels and channels. A continuous rule has first/second step ratio
   Δ₁/Δ₂ ≈ 1 (no jump on the first nudge).
2. **Detail kept.** The residual share w after a ±0.05 edit.
3. **Transfer.** For pairs of MERL presets (A, B), A's state is moved to B's coordinates
   and rendered keeping a share w of A's residual; the w closest to B's true image tells
   how far a source's residual still helps (it should fade with distance, or a distant
   edit keeps the old material's highlight).

Rules are printed with their figures; the chosen one is in brdfedit.material.
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from brdfedit import merl, nbrdf, synthetic
from brdfedit.material import Material
from brdfedit.space import Projection, Space, load_space

IN_HULL = ("blue-fabric", "gold-metallic-paint", "gray-plastic", "red-specular-plastic", "chrome")
OUT_OF_HULL = (
    "ggx-rough-gold",
    "pushed-blue-fabric",
    "pushed-gold-metallic-paint",
    "blend-pink-fabric-past-black-phenolic",
    "ggx-rough-silver",
    "beckmann-saturated-green-plastic",
)
ATTRIBUTES = ("glossy", "metallic", "rough")
STEP = 0.025
N_STEPS = 8
TRANSFER_PRESETS = (
    "alum-bronze", "black-fabric", "blue-acrylic", "blue-fabric", "blue-metallic-paint2",
    "brass", "cherry-235", "chrome", "dark-red-paint", "delrin", "gold-metallic-paint",
    "gray-plastic", "green-latex", "nickel", "pink-felt", "pvc", "red-specular-plastic",
    "silver-paint", "teflon", "white-paint",
)  # fmt: skip
WEIGHT_GRID = np.linspace(0.0, 1.0, 11)
#: Light direction (towards the light), view along +z.
LIGHT = np.array([-0.45, 0.55, 1.0])


# --------------------------------------------------------------------------- render


@dataclass
class SphereLookup:
    """Which table entries an orthographic sphere's pixels read (fixed for all frames)."""

    size: int
    pixels: npt.NDArray[np.intp]  # flat pixel index of each lit pixel
    cos_light: npt.NDArray[np.float64]  # n·l of each lit pixel
    in_space: npt.NDArray[np.bool_]  # whether the pixel's entry is one of the space's
    position: npt.NDArray[np.intp]  # index into ``entries`` for pixels in the space
    entries: npt.NDArray[np.intp]  # the space's entry indices needed (unique)
    grid_index: npt.NDArray[np.intp]  # flat grid index of each lit pixel


def sphere_lookup(space: Space, size: int) -> SphereLookup:
    c = (np.arange(size) + 0.5) / size * 2.0 - 1.0
    px, py = np.meshgrid(c, -c)
    r2 = px**2 + py**2
    inside = r2 < 1.0
    n = np.stack([px, py, np.sqrt(np.maximum(1.0 - r2, 0.0))], axis=-1)[inside]
    light = LIGHT / np.linalg.norm(LIGHT)
    view = np.array([0.0, 0.0, 1.0])
    # Any tangent frame will do for an isotropic BRDF.
    helper = np.where(np.abs(n[:, :1]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
    t = np.cross(helper, n)
    t /= np.linalg.norm(t, axis=1, keepdims=True)
    b = np.cross(n, t)
    wi = np.stack([t @ light, b @ light, n @ light], axis=-1)
    wo = np.stack([t @ view, b @ view, n @ view], axis=-1)
    lit = (wi[:, 2] > 0) & (wo[:, 2] > 0)
    th, td, pd = merl.directions_to_half_diff(wi[lit], wo[lit])
    grid = merl.angles_to_index(th, td, pd)
    mask = space.mask.reshape(-1)
    rank = np.cumsum(mask) - 1
    in_space = mask[grid]
    entries, position = np.unique(rank[grid[in_space]], return_inverse=True)
    pixels = np.flatnonzero(inside.reshape(-1))[lit]
    return SphereLookup(size, pixels, wi[lit, 2], in_space, position, entries, grid)


def render(
    lookup: SphereLookup,
    space: Space,
    lab: npt.NDArray[np.float64],
    projection: Projection,
    source: merl.MerlBRDF,
    weight: float,
) -> npt.NDArray[np.float64]:
    """Linear radiance of the lit pixels, (n_lit, 3), for coordinates ``lab``."""
    rho = np.empty((lookup.grid_index.size, 3))
    values = space.reconstruct_entries(lab, projection, weight, lookup.entries)
    rho[lookup.in_space] = values[:, lookup.position].T
    # Entries outside the space's mask are carried over from the source (as on save).
    outside = lookup.grid_index[~lookup.in_space]
    carried = source.stored.reshape(3, -1)[:, outside] * merl.SCALE[:, None]
    rho[~lookup.in_space] = np.maximum(carried.T, 0.0)
    return rho * lookup.cos_light[:, None]


# ---------------------------------------------------------------------------- rules

RuleFn = Callable[[float, float], float]


def _smoothstep(t: float) -> float:
    t = min(max(t, 0.0), 1.0)
    return t * t * (3.0 - 2.0 * t)


def candidate_rules() -> dict[str, RuleFn]:
    """Rule name → w(dx, da): dx = ‖x − x_source‖, da = RMS attribute change."""
    return {
        "none (w=0 once edited)": lambda dx, da: 1.0 if dx == 0.0 else 0.0,
        "old exp(-dx/0.15)": lambda dx, da: math.exp(-dx / 0.15),
        "full (w=1)": lambda dx, da: 1.0,
        "linear 1-dx/0.4": lambda dx, da: max(0.0, 1.0 - dx / 0.4),
        "gauss exp(-(dx/0.25)^2)": lambda dx, da: math.exp(-((dx / 0.25) ** 2)),
        "smoothstep dx 0..0.4": lambda dx, da: 1.0 - _smoothstep(dx / 0.4),
        "smoothstep attr-RMS 0..0.15": lambda dx, da: 1.0 - _smoothstep(da / 0.15),
        "smoothstep attr-RMS 0..0.25": lambda dx, da: 1.0 - _smoothstep(da / 0.25),
        "smoothstep attr-RMS 0..0.4": lambda dx, da: 1.0 - _smoothstep(da / 0.4),
        "chosen (residual_weight_for)": lambda dx, da: float("nan"),  # filled below
    }


# ----------------------------------------------------------------------- experiments


@dataclass
class Sequence:
    material: str
    outside: bool
    attribute: str
    sign: int
    labs: list[npt.NDArray[np.float64]]
    dx: list[float]
    da: list[float]
    chosen: list[float]


def edit_sequences(material: Material, outside: bool) -> list[Sequence]:
    start = material.attributes()
    names = list(start)
    lo_hi = material.reachable_ranges()
    out: list[Sequence] = []
    for attribute in ATTRIBUTES:
        for sign in (1, -1):
            seq = Sequence(
                material.name, outside, attribute, sign, [material.lab], [0.0], [0.0], [1.0]
            )
            for k in range(1, N_STEPS + 1):
                target = start[attribute] + sign * k * STEP
                lo, hi = lo_hi[attribute]
                if not (max(lo, 0.0) <= target <= min(hi, 1.0)):
                    break
                result = material.edit({attribute: target})
                if not result.reached[attribute]:
                    material.undo()
                    break
                now = material.attributes()
                seq.labs.append(material.lab)
                seq.dx.append(float(np.linalg.norm(material.x - material.x_source)))
                seq.da.append(float(np.sqrt(np.mean([(now[n] - start[n]) ** 2 for n in names]))))
                seq.chosen.append(material.residual_weight)
                material.undo()
            if len(seq.labs) >= 3:
                out.append(seq)
    return out


def step_changes(
    seq: Sequence,
    rule: RuleFn,
    chosen: bool,
    lookup: SphereLookup,
    space: Space,
    material: Material,
) -> list[float]:
    images = []
    for i, lab in enumerate(seq.labs):
        w = seq.chosen[i] if chosen else rule(seq.dx[i], seq.da[i])
        images.append(render(lookup, space, lab, material.projection, material.source, w))
    scale = float(np.mean(images[0]))
    return [
        float(np.mean(np.abs(images[k] - images[k - 1]))) / scale for k in range(1, len(images))
    ]


def transfer(space: Space, lookup: SphereLookup) -> list[tuple[float, float, float, float, float]]:
    """(dx, attribute RMS distance, best w, error at w=0, error at w=1) per ordered pair."""
    from brdfedit.solver import default_solver

    values = default_solver().values
    mats = []
    for name in TRANSFER_PRESETS:
        table = nbrdf.preset(name)
        mats.append((table, space.project(table)))
    out = []
    for i, (ta, pa) in enumerate(mats):
        for j, (tb, pb) in enumerate(mats):
            if i == j:
                continue
            truth = render(lookup, space, pb.lab, pb, tb, 1.0)
            scale = float(np.mean(truth))
            errors = [
                float(np.mean(np.abs(render(lookup, space, pb.lab, pa, ta, w) - truth))) / scale
                for w in WEIGHT_GRID
            ]
            dx = float(np.linalg.norm(pa.x - pb.x))
            da = float(np.sqrt(np.mean((values(pa.x) - values(pb.x)) ** 2)))
            best = float(WEIGHT_GRID[int(np.argmin(errors))])
            out.append((dx, da, best, errors[0], errors[-1]))
    return out


# ------------------------------------------------------------------------------ main


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", type=int, default=64, help="sphere image size in pixels")
    parser.add_argument("--json", help="also write the figures to this JSON file")
    parser.add_argument("--no-transfer", action="store_true", help="skip the transfer study")
    args = parser.parse_args()
    t0 = time.perf_counter()
    space = load_space()
    lookup = sphere_lookup(space, args.size)
    rules = candidate_rules()
    sequences: list[tuple[Sequence, Material]] = []
    for name in IN_HULL:
        m = Material(source=nbrdf.preset(name), name=name, space=space)
        sequences += [(s, m) for s in edit_sequences(m, outside=False)]
    for name in OUT_OF_HULL:
        m = Material(source=synthetic.outside_material(name), name=name, space=space)
        print(f"{name}: {m.gamut_distance:.3f} outside the MERL hull")
        sequences += [(s, m) for s in edit_sequences(m, outside=True)]
    print(f"{len(sequences)} edit sequences ({time.perf_counter() - t0:.0f} s)\n")

    figures: dict[str, object] = {"size": args.size, "step": STEP, "rules": {}}
    rules_out: dict[str, dict[str, object]] = {}
    figures["rules"] = rules_out
    for group, outside in (("in-hull presets", False), ("out-of-hull materials", True)):
        chosen_seqs = [(s, m) for s, m in sequences if s.outside == outside]
        dx05 = [s.dx[2] for s, _ in chosen_seqs]
        da05 = [s.da[2] for s, _ in chosen_seqs]
        print(
            f"== {group}: {len(chosen_seqs)} sequences; at ±0.05: dx median "
            f"{np.median(dx05):.3f} max {np.max(dx05):.3f}; attribute RMS change median "
            f"{np.median(da05):.3f} max {np.max(da05):.3f}"
        )
        print("   per-step image change (median over sequences), step k: ±0.025·(k−1) → ±0.025·k")
        header = "rule".ljust(30) + "".join(f"Δ{k}".rjust(7) for k in range(1, N_STEPS + 1))
        print(header + "  Δ1/Δ2: med  p90  max ≤1.5   w(±0.05): min  med")
        for rule_name, rule in rules.items():
            is_chosen = rule_name.startswith("chosen")
            per_step: list[list[float]] = [[] for _ in range(N_STEPS)]
            ratios, kept = [], []
            for seq, mat in chosen_seqs:
                changes = step_changes(seq, rule, is_chosen, lookup, space, mat)
                for k, c in enumerate(changes):
                    per_step[k].append(c)
                ratios.append(changes[0] / changes[1] if changes[1] > 0 else math.inf)
                kept.append(seq.chosen[2] if is_chosen else rule(seq.dx[2], seq.da[2]))
            medians = [float(np.median(v)) if v else float("nan") for v in per_step]
            share = float(np.mean(np.asarray(ratios) <= 1.5))
            print(
                rule_name.ljust(30)
                + "".join(f"{v:7.4f}" for v in medians)
                + f"  {np.median(ratios):9.2f} {np.percentile(ratios, 90):5.2f}"
                + f" {np.max(ratios):5.2f} {share:4.0%}"
                + f"  {np.min(kept):12.3f} {np.median(kept):5.3f}"
            )
            rules_out.setdefault(rule_name, {})[group] = {
                "median_step_change": medians,
                "ratio_median": float(np.median(ratios)),
                "ratio_p90": float(np.percentile(ratios, 90)),
                "ratio_max": float(np.max(ratios)),
                "ratio_share_le_1.5": share,
                "weight_at_0.05_min": float(np.min(kept)),
                "weight_at_0.05_median": float(np.median(kept)),
            }
        print()

    if not args.no_transfer:
        pairs = transfer(space, lookup)
        print("== transfer: A moved to B's coordinates; best share w of A's residual")
        rows = []
        for label, column, edges in (
            ("attribute RMS", 1, [0.0, 0.1, 0.15, 0.2, 0.25, 0.3, 0.4, 1.0]),
            ("dx", 0, [0.0, 0.2, 0.5, 0.8, 1.2, 10.0]),
        ):
            for lo, hi in itertools.pairwise(edges):
                sel = [p for p in pairs if lo <= p[column] < hi]
                if not sel:
                    continue
                best = float(np.mean([p[2] for p in sel]))
                e0 = float(np.median([p[3] for p in sel]))
                e1 = float(np.median([p[4] for p in sel]))
                rows.append(
                    {"by": label, "range": [lo, hi], "n": len(sel), "best_w": best,
                     "err_w0": e0, "err_w1": e1}
                )  # fmt: skip
                print(
                    f"{label} {lo:.2f}-{hi:.2f}: {len(sel):3d} pairs, mean best w {best:.2f}, "
                    f"median image error w=0 {e0:.3f}, w=1 {e1:.3f}"
                )
        figures["transfer"] = rows
    print(f"\ntotal {time.perf_counter() - t0:.0f} s")
    if args.json:
        with open(args.json, "w", encoding="utf-8") as fh:
            json.dump(figures, fh, indent=1)


if __name__ == "__main__":
    main()
