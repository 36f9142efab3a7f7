"""Cost of the finite-strain material update (issue 20 §2): printed, never asserted.

``respond`` on n = 1600 points (a 40 × 20 mesh's triangles) with 2 Maxwell branches and a
parallel dashpot (the brief's target: ≤ 10 ms per call), for deformation gradients near I and
at 50 % compression, with and without the sensitivity blocks, for both elastic laws; and the
plane-stress solve and the parameter sensitivities on the same points. Best of 20 calls.

Run alone with ``python benchmarks/bench_finite_law.py``.
"""

from __future__ import annotations

import os
import time

import numpy as np

from rheosim.physics import finite_strain as fs
from rheosim.physics.models import ParallelModel

N = 1600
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


def _gradients(rng, far):
    f = np.tile([1.0, 0.0, 0.0, 1.0, 1.0], (N, 1))
    if far:
        f[:, 0], f[:, 3] = 1.25, 0.5
    return f + 0.01 * rng.standard_normal((N, 5))


def main() -> None:
    rng = np.random.default_rng(0)
    print(f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores")
    print(f"respond, n = {N} points, 2 branches + dashpot (target <= 10 ms), best of 20:")
    for law_name, st in (("neo-hookean", fs.Stiffening()),
                         ("mooney-rivlin", fs.Stiffening("mooney-rivlin", 0.3))):
        law = fs.FiniteLaw(MODEL, 0.3, st)
        for far in (False, True):
            f = _gradients(rng, far)
            # a predictor one backward-Euler step (h = 0.05 s) behind f
            s = fs.respond(law, f, fs.initial_state(law, N), 0.05).state
            label = "50 % compression" if far else "near I"
            t = _best(lambda: fs.respond(law, f, s, 0.05))           # noqa: B023
            ts = _best(lambda: fs.respond(law, f, s, 0.05, True))    # noqa: B023
            t0 = _best(lambda: fs.respond(law, f, s, 0.0))           # noqa: B023
            r = fs.respond(law, f, s, 0.05)
            tp = _best(lambda: fs.parameter_sensitivity(law, f, s, 0.05, r))  # noqa: B023
            tps = _best(lambda: fs.plane_stress_response(law, f[:, :4], s, 0.05), 5)  # noqa: B023
            _, fzz = fs.plane_stress_response(law, f[:, :4], s, 0.05)
            warm = fzz * (1 + 1e-6 * rng.standard_normal(N))     # a previous Newton iterate's
            tpw = _best(lambda: fs.plane_stress_response(law, f[:, :4], s, 0.05,  # noqa: B023
                                                         fzz_guess=warm), 5)  # noqa: B023
            print(f"  {law_name:13s} {label:16s}: respond {t:6.2f} ms, with sensitivities "
                  f"{ts:6.2f} ms, beta = 0 {t0:6.2f} ms; parameter_sensitivity {tp:6.2f} ms; "
                  f"plane_stress_response {tps:6.2f} ms (warm start {tpw:6.2f} ms)")


if __name__ == "__main__":
    main()
