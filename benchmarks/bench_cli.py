"""The cost of the path around the solve (issue 19, item 8): printed, never asserted.

For ``rheosim simulate configs/clay.yaml -o OUT.h5 -q`` (40 × 20 mesh):

* import time of ``rheosim.cli`` + ``rheosim.commands.simulate`` in a fresh process, and the
  floor of the third-party packages a run cannot do without (NumPy, SciPy sparse/LAPACK/csgraph,
  h5py, pydantic, typer, PyYAML);
* whether the heavy optional packages are loaded (matplotlib, rich, scipy.optimize,
  scipy.spatial: none should be, without ``--plots``);
* the whole process's wall time (best of 3) against the solve alone (``simulate_config`` in a
  warm process, best of 3): the difference is what the CLI costs around the solve;
* the overhead as issue 19 states it (target 0.3 s on a quiet machine): in one fresh process
  running ``rheosim.cli.main``, its wall time (process start to exit, measured outside) minus
  the time spent inside ``rheosim.fe.solver.simulate`` (best of 5).

Without a writable bytecode cache (``PYTHONDONTWRITEBYTECODE``) every start also compiles
rheosim's own modules (~0.1 s): ``make bench`` runs after ``python -m compileall rheosim``.

Run alone with ``python benchmarks/bench_cli.py``.
"""

from __future__ import annotations

import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "configs" / "clay.yaml"
OPTIONAL = ("matplotlib", "rich", "scipy.optimize", "scipy.spatial")
FLOOR = "import numpy, scipy.sparse, scipy.sparse.csgraph, scipy.linalg.lapack, h5py, " \
        "pydantic, typer, yaml"


def _python(code: str) -> str:
    return subprocess.run([sys.executable, "-c", code], check=True, capture_output=True,
                          text=True, cwd=ROOT).stdout.strip()


def _import_seconds(statement: str) -> float:
    code = f"import time; t = time.perf_counter(); {statement}; print(time.perf_counter() - t)"
    return min(float(_python(code)) for _ in range(3))


def _loaded_optional(out: Path) -> list[str]:
    code = ("import sys; from rheosim.cli import app\n"
            f"sys.argv = ['rheosim', 'simulate', {str(CONFIG)!r}, '-o', {str(out)!r}, '-q']\n"
            "try:\n    app()\nexcept SystemExit:\n    pass\n"
            f"print(','.join(m for m in {OPTIONAL!r} if m in sys.modules))")
    return [m for m in _python(code).split(",") if m]


def _process_seconds(out: Path) -> float:
    exe = Path(sys.executable).with_name("rheosim")
    best = float("inf")
    for _ in range(3):
        start = time.perf_counter()
        subprocess.run([str(exe), "simulate", str(CONFIG), "-o", str(out), "-q"], check=True,
                       cwd=ROOT)
        best = min(best, time.perf_counter() - start)
    return best


_TIMED_MAIN = """
import os, sys, time
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # what main() sets before NumPy loads
import rheosim.fe.solver as solver
from rheosim.cli import main
inner, spent = solver.simulate, [0.0]
def timed(*args, **kwargs):
    start = time.perf_counter()
    try:
        return inner(*args, **kwargs)
    finally:
        spent[0] += time.perf_counter() - start
solver.simulate = timed
sys.argv = ["rheosim", *sys.argv[1:]]
try:
    main()
except SystemExit as exc:
    assert not exc.code, exc.code
sys.stderr.write(f"solve {spent[0]!r}\\n")
"""


def _overhead_seconds(out: Path) -> tuple[float, float]:
    """(process wall time - its time inside solver.simulate, that solve time): best of 5."""
    best = (float("inf"), 0.0)
    for _ in range(5):
        start = time.perf_counter()
        run = subprocess.run([sys.executable, "-c", _TIMED_MAIN, "simulate", str(CONFIG), "-o",
                              str(out), "-q"], check=True, capture_output=True, text=True,
                             cwd=ROOT)
        wall = time.perf_counter() - start
        solve = float(run.stderr.strip().splitlines()[-1].split()[1])
        best = min(best, (wall - solve, solve))
    return best


def _solve_seconds() -> float:
    from rheosim.commands.common import simulate_config
    from rheosim.io.config import load_config

    loaded = load_config(CONFIG)
    simulate_config(loaded)  # warm: lazy imports, BLAS buffers
    best = float("inf")
    for _ in range(3):
        start = time.perf_counter()
        simulate_config(loaded)
        best = min(best, time.perf_counter() - start)
    return best


def main() -> None:
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "x.h5"
        rows = [
            ("import rheosim.cli + commands.simulate",
             _import_seconds("import rheosim.cli, rheosim.commands.simulate")),
            ("import floor (numpy, scipy, h5py, pydantic, typer, yaml)", _import_seconds(FLOOR)),
            ("rheosim simulate clay (whole process)", _process_seconds(out)),
            ("solve alone (simulate_config, warm)", _solve_seconds()),
        ]
        optional = _loaded_optional(out)
        overhead, solve = _overhead_seconds(out)
    width = max(len(r[0]) for r in rows)
    for name, seconds in rows:
        print(f"{name:<{width}}  {seconds:7.3f} s")
    print(f"{'around the solve (process - solve)':<{width}}  {rows[2][1] - rows[3][1]:7.3f} s")
    print(f"{'one process: wall - inside solver.simulate':<{width}}  {overhead:7.3f} s "
          f"(its solve {solve:.3f} s; target 0.3 s on a quiet machine)")
    print(f"{'optional packages loaded':<{width}}  {', '.join(optional) or 'none'}")


if __name__ == "__main__":
    main()
