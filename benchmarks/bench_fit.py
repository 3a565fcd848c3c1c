"""Does the entry subsample bias the fits? Fit time per subsample size.

Run: ``.venv/bin/python benchmarks/bench_fit.py [--model ggx] [--quick]``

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

from brdfedit import analytic, fit, merl, nbrdf

PRESETS = ("blue-fabric", "gold-metallic-paint", "chrome", "red-plastic", "nickel", "pearl-paint")
DENSE = 100_000
COMMON = 50_000


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--model", choices=fit.MODELS, default="ggx")
    parser.add_argument("--quick", action="store_true", help="two presets")
    args = parser.parse_args()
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
