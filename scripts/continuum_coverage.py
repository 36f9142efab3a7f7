"""Coverage of the reported 95 % intervals on continuum data (printed; the test asserts ≥ 88 %).

For each stored continuum case (``tests/data/continuum_*.npz``) and fit mesh, ``N`` noise draws
(1 % force noise, 20 µm on every marker coordinate) are fitted with fit-shape (continuum) and a
free two-layer force fit, and the fraction of 95 % intervals that contain the truth is printed
for γ, Σc and each E_i, c_i, with the mean error and mean reported uncertainty.

Run ``.venv/bin/python scripts/continuum_coverage.py [N]`` from the repository root.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from rheosim.fe.extrapolate import RefinementLevels  # noqa: E402
from rheosim.fit.force import fit_force  # noqa: E402
from rheosim.fit.options import FitOptions, ForceErrors, ShapeOptions
from rheosim.fit.shape import fit_shape  # noqa: E402
from tests.fit.continuum_data import CLAY, PROTOCOL, experiment, reference  # noqa: E402


def main(n: int) -> int:
    truth = np.array([*CLAY.E, *CLAY.c])
    for name in ("clay", "gel42", "offset_slip"):
        ref = reference(name)
        for nx, ny in ((40, 20), (30, 10)):
            quasi = ref.quasi(nx, ny)
            levels = RefinementLevels.build(quasi)
            hit = np.zeros(6)
            err, unc = [], []
            for seed in range(n):
                ex = experiment(ref, CLAY, np.random.default_rng(5000 + seed))
                s = fit_shape(quasi, ex.markers, ex.time, ex.force, PROTOCOL,
                              ShapeOptions(levels=levels), recovery_model=CLAY)
                f = fit_force(ex.time, ex.force, s.g, PROTOCOL,
                              options=FitOptions(n_layers=2, n_starts=4), shape=s,
                              errors=ForceErrors(g_se=s.g_se))
                lo_g, hi_g = s.interval("poisson")
                lo_s, hi_s = s.interval("viscosity_sum")
                hit += [lo_g <= ref.poisson <= hi_g, lo_s <= sum(CLAY.c) <= hi_s,
                        *((f.ci95_low <= truth) & (truth <= f.ci95_high))]
                err.append([s.poisson - ref.poisson, s.viscosity_sum / sum(CLAY.c) - 1,
                            *(f.values / truth - 1)])
                unc.append([np.hypot(s.poisson_se, s.poisson_mesh_se),
                            np.hypot(s.viscosity_sum_se, s.viscosity_sum_mesh_se)
                            / s.viscosity_sum,
                            *np.hypot(f.standard_errors / f.values, f.mesh_rel_se)])
            e, u = np.mean(err, axis=0), np.mean(unc, axis=0)
            names = ["γ", "Σc", "E1", "E2", "c1", "c2"]
            print(f"{name} {nx}x{ny}: coverage " + ", ".join(
                f"{k} {h / n:.0%}" for k, h in zip(names, hit, strict=True)))
            print("    mean error / mean combined SE: " + ", ".join(
                f"{k} {ei:+.2e}/{ui:.2e}" for k, ei, ui in zip(names, e, u, strict=True)))
    return 0


if __name__ == "__main__":
    sys.exit(main(int(sys.argv[1]) if len(sys.argv) > 1 else 50))
