"""Image error of the Mitsuba 3 export against our render of the original table.

Run: ``.venv/bin/python benchmarks/bench_export.py [--model ggx] [--size 128] [--quick]``

For each preset: fit it (:func:`brdfedit.fit.fit`, cached), write the Mitsuba scene
(:func:`brdfedit.export.mitsuba_scene_xml`: unit sphere, orthographic camera, one
directional light from (0.5, 0.5, 1)), render it with Mitsuba (``scalar_rgb``), and
compare with two numpy renders of the same view and light
(``tests/render_reference.py``):

- *vs fit*: the fit in closed form at the pixel centres — how faithfully the export
  represents the fit (Mitsuba's exact Fresnel vs Schlick's, pixel integration);
- *vs table*: the original MERL table (trilinear lookup) — the whole way out, fit
  error included: what a user sees change when taking the material to Mitsuba.

The error is the per-pixel relative error of the RGB sum, |Σ mitsuba − Σ ref| / Σ ref,
over the sphere's pixels within radius 0.95 (the silhouette is left out: Mitsuba
integrates over the pixel, the references sample its centre) with Σ ref > 1e-4;
the median and 90th percentile over those pixels are printed, and for *vs table* also
the relative L1 error Σ|Σ mitsuba − Σ ref| / Σ Σ ref over the same pixels (per-pixel
ratios blow up on the near-black flanks of metals); then the medians over the presets.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from brdfedit import export, fit, nbrdf
from render_reference import ortho_sphere, render_sphere_reference, to_local

PRESETS = (
    "blue-fabric",
    "gold-metallic-paint",
    "chrome",
    "white-diffuse-bball",
    "red-plastic",
    "nickel",
    "pearl-paint",
    "green-metallic-paint",
    "black-soft-plastic",
    "alum-bronze",
)
LIGHT = (0.5, 0.5, 1.0)
RADIUS = 0.95


def _closed_form(result: fit.FitResult, size: int) -> np.ndarray:
    normals, inside, _ = ortho_sphere(size)
    n = np.where(inside[..., None], normals, [[0.0, 0.0, 1.0]])
    l_dir = np.asarray(LIGHT) / np.linalg.norm(LIGHT)
    wi, wo = to_local(n, np.broadcast_to(l_dir, n.shape), np.broadcast_to([0, 0, 1.0], n.shape))
    cos_i = np.clip(np.sum(n * l_dir, -1), 0, None)
    return result.evaluate_dirs(wi, wo) * cos_i[..., None] * inside[..., None]


def _errors(image: np.ndarray, ref: np.ndarray, keep: np.ndarray) -> tuple[float, float, float]:
    a, b = image.sum(-1), ref.sum(-1)
    use = keep & (b > 1e-4)
    rel = np.abs(a - b)[use] / b[use]
    # Σ|a − b| / Σ b over the same pixels: not dominated by near-black pixels, where a
    # per-pixel ratio of a metal's dark flank explodes.
    l1 = float(np.abs(a - b)[use].sum() / b[use].sum())
    return float(np.median(rel)), float(np.percentile(rel, 90)), l1


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--model", choices=fit.MODELS, default="ggx")
    parser.add_argument("--size", type=int, default=128)
    parser.add_argument("--spp", type=int, default=16)
    parser.add_argument("--quick", action="store_true", help="three presets")
    args = parser.parse_args()
    import mitsuba as mi

    mi.set_variant("scalar_rgb")
    presets = PRESETS[:3] if args.quick else PRESETS
    _, inside, radius = ortho_sphere(args.size)
    keep = inside & (radius < RADIUS)
    rows = []
    print(f"model {args.model}, {args.size}x{args.size}, {args.spp} spp, light {LIGHT}")
    print(
        f"{'preset':<22}{'fit rel.err':>12}{'vs fit med':>12}{'p90':>8}"
        f"{'vs table med':>14}{'p90':>8}{'L1':>8}{'render s':>10}"
    )
    with tempfile.TemporaryDirectory() as folder:
        for name in presets:
            table = nbrdf.preset(name)
            result = fit.fit(table, args.model, source=name)
            scene = Path(folder) / f"{name}.xml"
            scene.write_text(
                export.mitsuba_scene_xml(result, light=LIGHT, size=args.size, spp=args.spp)
            )
            t0 = time.perf_counter()
            image = np.array(mi.render(mi.load_file(str(scene))))
            seconds = time.perf_counter() - t0
            ours_table, _, _ = render_sphere_reference(table.rgb, args.size, LIGHT)
            vs_fit = _errors(image, _closed_form(result, args.size), keep)
            vs_table = _errors(image, ours_table, keep)
            rows.append((vs_fit[0], vs_table[0], vs_table[2]))
            print(
                f"{name:<22}{result.relative_error:>12.4f}{vs_fit[0]:>12.4f}{vs_fit[1]:>8.4f}"
                f"{vs_table[0]:>14.4f}{vs_table[1]:>8.4f}{vs_table[2]:>8.4f}{seconds:>10.2f}"
            )
    med = np.median(np.array(rows), axis=0)
    print(
        f"median over {len(rows)} presets: vs fit {med[0]:.4f}; vs table {med[1]:.4f} "
        f"(per-pixel median), {med[2]:.4f} (L1)"
    )


if __name__ == "__main__":
    main()
