"""FE engine performance (issues 3 and 10, "Performance"): printed, never asserted.

Paper-like protocol: t_p = 5 s, t_h = 60 s, t_r = 200 s, two Maxwell layers (Table I, clay),
0.06 × 0.02 × 0.03 m block, ρ = 1200 kg/m³, stick plate a quarter of the width at the centre,
fixed floor, "right" diagonal meshes 20×10 … 160×80 with grid lines at the plate edges (40×20:
1,618 free dofs while the plate is attached). For each mesh, fixed steps dt = 0.01 s (26,500
steps) against error-controlled steps with the default tolerances: accepted/rejected steps,
factorizations, wall time, plate-force error against a reference (max over the samples up to
the release, ÷ peak; also excluding the first 0.1 s after each velocity jump, where the
inertial transient that dt = 0.001 partly resolves and larger steps damp dominates), and for
the fixed run the per-step cost, one back-substitution and peak memory ÷ stored outputs.

Reference: fixed dt = 0.001 s (265,000 steps) on 20×10 and 40×20; on 80×40 and 160×80, where
that costs minutes to an hour, an adaptive run at rtol = 1e-7, atol = 1e-12 (its own error
against dt = 0.001 is printed on the two small meshes, where both exist).

Memory method (one simulation per mesh, no second traced run): each mesh runs in a fresh Python
process, which first does a short warm-up simulation on a 4×2 mesh (lazy imports, BLAS
buffers; tiny, so it leaves little freed heap memory for the timed run to reuse), then resets
the kernel's peak-RSS mark (``/proc/self/clear_refs`` ← 5) and reads VmRSS; the reported peak
is VmHWM − VmRSS over the timed simulation: every byte it touched, NumPy, LAPACK (banded or
SuperLU factor) and Python objects alike. Where clear_refs is unavailable, ru_maxrss is used
instead (then the warm-up's peak is a floor under the figure; it is far smaller here).

Run alone with ``python benchmarks/bench_fe.py [sizes...]``, e.g. ``40x20``.
"""

from __future__ import annotations

import json
import resource
import subprocess
import sys
import time

import numpy as np

from rheosim.fe.assembly import connection_matrices, mass_matrix, stiffness_per_modulus
from rheosim.fe.constraints import boundary_dofs
from rheosim.fe.linsys import single_threaded_blas
from rheosim.fe.mesh import node_sets, plate_edges, rectangle_mesh
from rheosim.fe.protocol import push_hold_release
from rheosim.fe.solver import Body, OutputOptions, SolverOptions, simulate
from rheosim.fe.stepping import make_ordering, phase_system
from rheosim.physics.models import ParallelModel

W, H, THICK, RHO, GAMMA = 0.06, 0.02, 0.03, 1200.0, 0.2902
MODEL = ParallelModel(E=(3.1753e4, 7.2168e4), c=(1.3291e7, 6.9737e5))
PROTOCOL = push_hold_release(1e-3, 5.0, 60.0, 200.0, W / 4, W / 2, contact="stick", floor="fixed")
WARM_UP = push_hold_release(1e-3, 0.05, 0.05, 0.05, W / 4, W / 2, contact="stick", floor="fixed")
DT, OUTPUT_EVERY = 0.01, 100
FINE_DT, TIGHT = 0.001, dict(rtol=1e-7, atol=1e-12)
SMALL = ((20, 10), (40, 20))  # meshes with a dt = 0.001 reference
SIZES = ((20, 10), (40, 20), (80, 40), (160, 80))


def bench_mesh(nx: int, ny: int):
    return rectangle_mesh(W, H, nx, ny, "right",
                          x_breaks=plate_edges(PROTOCOL.plate_width, PROTOCOL.plate_center))


def back_substitution_time(mesh) -> tuple[float, int, str]:
    """Seconds per back-substitution of the push/hold BDF2 matrix, its size and back end."""
    J_lambda, J_mu = connection_matrices(mesh, THICK)
    Mg = stiffness_per_modulus(J_lambda, J_mu, GAMMA)
    M = mass_matrix(mesh, THICK, RHO)
    sets = node_sets(mesh, PROTOCOL.plate_width, PROTOCOL.plate_center)
    bd = boundary_dofs(mesh, sets, PROTOCOL.contact, PROTOCOL.floor, PROTOCOL.plate_center)
    order = make_ordering(Mg, M, bd.constrained(True), bd.plate_y, np.zeros(0, np.int64))
    with single_threaded_blas():
        system = phase_system(order, MODEL, False, 2 * DT / 3)
        rhs = np.random.default_rng(0).standard_normal(order.nf)
        best = np.inf
        reps = max(20, int(2e5 // order.nf))
        for _ in range(5):
            t0 = time.perf_counter()
            for _ in range(reps):
                system.factor.solve(rhs.copy())
            best = min(best, (time.perf_counter() - t0) / reps)
        # the copy is part of every step too; subtract nothing (conservative ratio)
    return best, order.nf, system.factor.backend


def _proc_status(*keys: str) -> dict[str, int]:
    """Fields of /proc/self/status in bytes (VmRSS, VmHWM)."""
    out = {}
    with open("/proc/self/status") as fh:
        for line in fh:
            key, _, value = line.partition(":")
            if key in keys:
                out[key] = int(value.split()[0]) * 1024
    return out


def _force_error(res, ref) -> tuple[float, float]:
    """max |F − F_ref| ÷ peak over ref's samples up to the release; and excluding 0.1 s after
    each velocity jump (t = 0, t_p)."""
    t = ref.time[(ref.time > 0) & (ref.time <= PROTOCOL.release_time)]
    f_ref = ref.force_at(t)
    err = np.abs(res.force_at(t) - f_ref) / np.abs(f_ref).max()
    late = (t > 0.1) & ((t < PROTOCOL.push_time) | (t > PROTOCOL.push_time + 0.1))
    return float(err.max()), float(err[late].max())


def child(nx: int, ny: int) -> dict:
    """Timed fixed and adaptive simulations, their errors, peak-RSS increase (fresh process)."""
    # warm-up on a tiny mesh: lazy imports and BLAS buffers, but little freed heap memory that
    # the timed run could reuse unseen by the RSS mark
    simulate(Body(bench_mesh(4, 2), THICK, RHO), MODEL, GAMMA, WARM_UP, SolverOptions(dt=DT))
    simulate(Body(bench_mesh(4, 2), THICK, RHO), MODEL, GAMMA, WARM_UP)
    mesh = bench_mesh(nx, ny)
    try:
        with open("/proc/self/clear_refs", "w") as fh:
            fh.write("5")  # reset VmHWM to the current RSS
        method = "VmHWM-VmRSS"
        before = _proc_status("VmRSS")["VmRSS"]
    except OSError:
        method = "ru_maxrss-VmRSS"
        before = _proc_status("VmRSS")["VmRSS"] if sys.platform.startswith("linux") else 0
    t0 = time.perf_counter()
    res = simulate(Body(mesh, THICK, RHO), MODEL, GAMMA, PROTOCOL, SolverOptions(dt=DT),
                   OutputOptions(every=OUTPUT_EVERY))
    wall = time.perf_counter() - t0
    if method == "VmHWM-VmRSS":
        peak = _proc_status("VmHWM")["VmHWM"]
    else:
        peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024  # KiB on Linux
    out_bytes = sum(a.nbytes for a in (res.time, res.plate_force, res.output_time,
                                       res.displacement, res.held_shape, res.final_shape,
                                       res.initial_shape))
    t0 = time.perf_counter()
    ada = simulate(Body(mesh, THICK, RHO), MODEL, GAMMA, PROTOCOL,
                   output=OutputOptions(interval=1.0))
    wall_ada = time.perf_counter() - t0
    if (nx, ny) in SMALL:
        ref = simulate(Body(mesh, THICK, RHO), MODEL, GAMMA, PROTOCOL, SolverOptions(dt=FINE_DT),
                       OutputOptions(every=10**7))
        tight = simulate(Body(mesh, THICK, RHO), MODEL, GAMMA, PROTOCOL, SolverOptions(**TIGHT))
        ref_note = "dt=0.001 (tight adaptive vs it: {:.1e} / {:.1e})".format(
            *_force_error(tight, ref))
    else:
        ref = simulate(Body(mesh, THICK, RHO), MODEL, GAMMA, PROTOCOL, SolverOptions(**TIGHT))
        ref_note = "adaptive rtol=1e-7"
    c, a = res.counts, ada.counts
    return dict(wall=wall, steps=res.time.size - 1, peak=peak - before, out=out_bytes,
                method=method, fact=c.factorizations, err=_force_error(res, ref),
                wall_ada=wall_ada, acc=a.accepted, rej=a.rejected, fact_ada=a.factorizations,
                err_ada=_force_error(ada, ref), ref=ref_note)


def run(nx: int, ny: int) -> dict:
    proc = subprocess.run([sys.executable, __file__, "--child", f"{nx}x{ny}"],
                          capture_output=True, text=True, check=True)
    r = json.loads(proc.stdout.strip().splitlines()[-1])
    solve, nf, backend = back_substitution_time(bench_mesh(nx, ny))
    r.update(mesh=f"{nx}x{ny}", dofs=nf, backend=backend, per_step=r["wall"] / r["steps"],
             solve=solve)
    return r


def _size(arg: str) -> tuple[int, int]:
    nx, ny = (int(v) for v in arg.lower().split("x"))
    return nx, ny


def main(argv: list[str] | None = None) -> None:
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ["--child"]:
        print(json.dumps(child(*_size(argv[1]))))
        return
    sizes = [_size(a) for a in argv] or SIZES
    print("protocol t_p=5 s, t_h=60 s, t_r=200 s, two Maxwell layers, stick plate; fixed "
          f"dt={DT} s vs adaptive (default rtol/atol); force error ÷ peak: all / >0.1 s after "
          "jumps")
    head = (f"{'mesh':>8} {'dofs':>6} | {'fixed s':>7} {'steps':>6} {'fact':>4} "
            f"{'err':>15} {'step µs':>7} {'solve µs':>8} {'mem×':>5} | {'adapt s':>7} "
            f"{'acc':>4} {'rej':>3} {'fact':>4} {'err':>15} | reference")
    print(head)
    method = ""
    for nx, ny in sizes:
        r = run(nx, ny)
        method = r["method"]
        e, ea = r["err"], r["err_ada"]
        print(f"{r['mesh']:>8} {r['dofs']:>6} | {r['wall']:7.2f} {r['steps']:>6} {r['fact']:>4} "
              f"{e[0]:7.1e}/{e[1]:7.1e} {r['per_step'] * 1e6:7.1f} {r['solve'] * 1e6:8.1f} "
              f"{r['peak'] / r['out']:5.2f} | {r['wall_ada']:7.3f} {r['acc']:>4} {r['rej']:>3} "
              f"{r['fact_ada']:>4} {ea[0]:7.1e}/{ea[1]:7.1e} | {r['ref']}", flush=True)
    print(f"mem× = increase of the peak RSS over the fixed-step run ÷ its stored outputs "
          f"({method})")
    print("targets: adaptive 40x20 <= 0.15 s, 160x80 <= 8 s; force error vs dt=0.01 <= 1e-4")


if __name__ == "__main__":
    main()
