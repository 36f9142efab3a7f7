"""Cost of the finite-strain material update (issue 20 §2): printed, never asserted.

``respond`` with 2 Maxwell branches and a parallel dashpot on n = 24 (one element's worth: the
fixed per-call cost), 1600 and 3200 points (a 40 × 20 mesh's triangles / quadrature points), for
deformation gradients near I and at 50 % compression, for both elastic laws: without and with
the sensitivity blocks, at β = 0, ``parameter_sensitivity``, and the plane-stress solve cold and
warm-started (the engine passes the last F_zz). Targets of the FE engine's brief (n = 3200,
neo-Hookean): respond ≤ 3 ms, with sensitivities ≤ 8 ms; n = 24: ≤ 1 ms. Best of 20 calls
(5 for plane stress).

Run alone with ``python benchmarks/bench_finite_law.py [n ...]``.
"""

from __future__ import annotations

import os
import sys
import time

import numpy as np

from rheosim.physics import finite_strain as fs
from rheosim.physics.models import ParallelModel

SIZES = (24, 1600, 3200)
MODEL = ParallelModel(E=(1.0e4, 3.0e4), c=(1.0e4, 3.0e5), dashpot=2.0e3)


def _best(fn, repeat=20):
    """Best wall time of ``repeat`` calls, ms (the machine may be shared: best-of filters the
    other processes' interference; the load average is printed with the figures)."""
    fn()
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return 1e3 * min(times)


def _gradients(rng, n, far):
    f = np.tile([1.0, 0.0, 0.0, 1.0, 1.0], (n, 1))
    if far:
        f[:, 0], f[:, 3] = 1.25, 0.5
    return f + 0.01 * rng.standard_normal((n, 5))


def main(sizes=SIZES) -> None:
    rng = np.random.default_rng(0)
    print(f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores; 2 branches + "
          "dashpot, times in ms (best of 20; plane stress best of 5)")
    print(f"{'law':13s} {'n':>5s} {'state':8s} {'respond':>8s} {'+sens':>8s} {'beta=0':>8s} "
          f"{'param':>8s} {'ps cold':>8s} {'ps warm':>8s}")
    for n in sizes:
        for law_name, st in (("neo-hookean", fs.Stiffening()),
                             ("mooney-rivlin", fs.Stiffening("mooney-rivlin", 0.3))):
            law = fs.FiniteLaw(MODEL, 0.3, st)
            for far in (False, True):
                f = _gradients(rng, n, far)
                # a predictor one backward-Euler step (h = 0.05 s) behind f
                s = fs.respond(law, f, fs.initial_state(law, n), 0.05).state
                t = _best(lambda: fs.respond(law, f, s, 0.05))           # noqa: B023
                ts = _best(lambda: fs.respond(law, f, s, 0.05, True))    # noqa: B023
                t0 = _best(lambda: fs.respond(law, f, s, 0.0))           # noqa: B023
                r = fs.respond(law, f, s, 0.05)
                tp = _best(lambda: fs.parameter_sensitivity(law, f, s, 0.05, r))  # noqa: B023
                tps = _best(lambda: fs.plane_stress_response(law, f[:, :4], s, 0.05),  # noqa: B023
                            5)
                _, fzz = fs.plane_stress_response(law, f[:, :4], s, 0.05)
                warm = fzz * (1 + 1e-6 * rng.standard_normal(n))     # a previous Newton iterate's
                tpw = _best(lambda: fs.plane_stress_response(law, f[:, :4], s, 0.05,  # noqa: B023
                                                             fzz_guess=warm), 5)  # noqa: B023
                label = "far" if far else "near I"
                print(f"{law_name:13s} {n:5d} {label:8s} {t:8.2f} {ts:8.2f} {t0:8.2f} {tp:8.2f} "
                      f"{tps:8.2f} {tpw:8.2f}", flush=True)


if __name__ == "__main__":
    main(tuple(int(a) for a in sys.argv[1:]) or SIZES)
