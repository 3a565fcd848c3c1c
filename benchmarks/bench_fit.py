"""Exports judged in image space, and the entry subsample's bias.

Run: ``.venv/bin/python benchmarks/bench_fit.py [--materials a,b,...] [--size 64]``
prints, per MERL material, mean ꟻLIP and energy ratio of the Mitsuba export's render
against the table's (through the ``merl`` plugin) on the export's own scene, for the
export main used to write (Lambert + GGX fit as a diffuse/roughconductor blend:
"before") and for the fit of the Mitsuba plugin itself (:mod:`brdfedit.consumer_fit`:
"after"), and glTF's metallicFactor and base colour before and after. Then the
targets of issue 19 (median ꟻLIP ≤ 0.08, none above 0.15, energy within ±10 %).

Run: ``.venv/bin/python benchmarks/bench_fit.py --subsample [--model ggx] [--quick]``
for the subsample check below.

For a few presets, fits on the batch's subsample (:data:`brdfedit.analytic.BATCH_ENTRIES`),
on the default one of ``brdfedit fit`` (:data:`brdfedit.fit.FIT_ENTRIES`) and on a dense
one (100,000 entries), then measures every fit's relative error on the same 50,000 other
entries. Printed per preset and size: α, F0, Y(ρd), Y(ks), the relative error on the
common entries and the fit's wall time; then the largest relative parameter change of
the small subsamples against the dense fit. All in one run, on this machine.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from brdfedit import analytic, consumer_fit, export, fit, merl, nbrdf

PRESETS = ("blue-fabric", "gold-metallic-paint", "chrome", "red-plastic", "nickel", "pearl-paint")
DENSE = 100_000
COMMON = 50_000


#: The materials of the consumer test (tests/test_consumer_fits.py).
CONSUMER_MATERIALS = (
    "brass",
    "chrome",
    "aluminium",
    "nickel",
    "ss440",
    "alum-bronze",
    "steel",
    "tungsten-carbide",
    "black-phenolic",
    "yellow-phenolic",
    "red-plastic",
    "gray-plastic",
    "blue-acrylic",
    "green-acrylic",
    "white-fabric",
    "blue-fabric",
    "red-fabric",
    "pink-fabric",
    "gold-metallic-paint",
    "blue-metallic-paint2",
    "white-paint",
    "black-soft-plastic",
)


def consumers(names: list[str], size: int, spp: int) -> None:
    """The image-space table (see the module docstring)."""
    from brdfedit import mitsuba as bm

    print(f"Mitsuba scalar_rgb, export scene at {size} px, {spp} spp; HDR-FLIP, whole image")
    print(
        f"{'material':<22}{'before':>8}{'E':>6}{'after':>8}{'E':>6}  {'plugin':<15}"
        f"{'gltf m':>7}{'->':>3}{'m':>5}  base after        gltf FLIP  E    s"
    )
    flips, energies, old_flips = [], [], []
    for name in names:
        t0 = time.perf_counter()
        table = nbrdf.preset(name)
        reference = bm.table_render(table, size=size, spp=spp)
        old = fit.fit(table, "ggx", use_cache=False, source=name)
        old_image = bm.render_scene_xml(export.mitsuba_scene_xml(old, size=size, spp=spp))
        old_flip, old_e = bm.compare_images(reference, old_image)
        new = consumer_fit.consumer_fit(table, "mitsuba", use_cache=False, source=name)
        check = bm.check_fit(table, new, size=size, spp=spp, table_image=reference)
        gltf = consumer_fit.consumer_fit(table, "gltf", use_cache=False, source=name)
        gcheck = bm.check_fit(table, gltf, size=size, spp=spp, table_image=reference)
        old_g = export.gltf_material(old)
        new_g = export.gltf_material(gltf)
        base = ",".join(f"{v:.2f}" for v in new_g["baseColorFactor"])
        print(
            f"{name:<22}{old_flip:>8.3f}{old_e:>6.2f}{check.flip:>8.3f}{check.energy_ratio:>6.2f}"
            f"  {new.plugin:<15}{old_g['metallicFactor']:>7.2f}{'':>3}"
            f"{new_g['metallicFactor']:>5.2f}  {base:<17} {gcheck.flip:>6.3f} "
            f"{gcheck.energy_ratio:>5.2f} {time.perf_counter() - t0:>4.0f}"
            + (f"  [{new.bound_note()}]" if new.at_bound else "")
        )
        flips.append(check.flip)
        energies.append(check.energy_ratio)
        old_flips.append(old_flip)
    f, e = np.asarray(flips), np.asarray(energies)
    print(
        f"before: median FLIP {np.median(old_flips):.3f}, max {np.max(old_flips):.3f}; "
        f"after: median {np.median(f):.3f} (target <= 0.08), max {f.max():.3f} (<= 0.15), "
        f"energy {e.min():.2f}..{e.max():.2f} (0.90..1.10); "
        f"{int(np.sum(f > 0.15))} above 0.15, {int(np.sum(np.abs(e - 1) > 0.1))} outside ±10 %"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--model", choices=fit.MODELS, default="ggx")
    parser.add_argument("--quick", action="store_true", help="two presets")
    parser.add_argument("--subsample", action="store_true", help="the subsample check")
    parser.add_argument("--materials", default=",".join(CONSUMER_MATERIALS))
    parser.add_argument("--size", type=int, default=64)
    parser.add_argument("--spp", type=int, default=4)
    args = parser.parse_args()
    if not args.subsample:
        consumers(args.materials.split(","), args.size, args.spp)
        return
    sizes = (analytic.BATCH_ENTRIES, fit.FIT_ENTRIES, DENSE)
    common = fit.sample_entries(COMMON, seed=99)
    geo_common = fit.EntrySample.from_index(common)
    lum = analytic.LUMINANCE
    print(f"model {args.model}; errors on {COMMON} common entries (another subsample)")
    print(
        f"{'preset':<22}{'entries':>8}{'alpha':>9}{'F0':>7}{'Y(kd)':>8}{'Y(ks)':>8}"
        f"{'rel.err':>9}{'fit s':>8}"
    )
    worst = {size: 0.0 for size in sizes[:-1]}
    for name in PRESETS[:2] if args.quick else PRESETS:
        rows = {}
        mask = np.zeros(merl.N_ENTRIES, dtype=bool)
        for size in sizes:
            mask[fit.sample_entries(size)] = True
        mask[common] = True
        picked = np.flatnonzero(mask)
        rho_all = np.maximum(nbrdf.tabulate(name, mask.reshape(merl.SHAPE)), 0.0)
        rho_common = rho_all[:, np.searchsorted(picked, common)].astype(np.float64)
        for size in sizes:
            index = fit.sample_entries(size)
            rho = rho_all[:, np.searchsorted(picked, index)].astype(np.float64)
            t0 = time.perf_counter()
            result = fit.fit_entries(rho, fit.EntrySample.from_index(index), args.model)
            seconds = time.perf_counter() - t0
            values = fit.model_values(
                args.model,
                geo_common,
                result.diffuse,
                result.specular,
                result.roughness,
                result.f0,
            )
            _, rel = fit.loss_terms(values, rho_common, geo_common.weights)
            rows[size] = (result, rel)
            print(
                f"{name:<22}{size:>8}{result.roughness:>9.4f}{result.f0:>7.3f}"
                f"{lum @ result.diffuse:>8.4f}{lum @ result.specular:>8.4f}{rel:>9.4f}"
                f"{seconds:>8.2f}"
            )
        dense, dense_rel = rows[DENSE]
        for size in sizes[:-1]:
            result, rel = rows[size]
            change = max(
                abs(result.roughness / dense.roughness - 1.0),
                abs(rel / dense_rel - 1.0),
            )
            worst[size] = max(worst[size], change)
    for size, change in worst.items():
        print(
            f"{size} entries vs {DENSE}: largest relative change of alpha or of the error "
            f"on the common entries: {change:.3f}"
        )


if __name__ == "__main__":
    main()
