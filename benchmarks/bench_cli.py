"""The cost of the path around the solve (issue 19, item 8): printed, never asserted.

* import time of ``rheosim.cli`` + ``rheosim.commands.simulate`` in a fresh process, and the
  floor of the third-party packages a run cannot do without (NumPy, SciPy sparse/LAPACK/csgraph,
  h5py, pydantic, typer, PyYAML);
* whether the heavy optional packages are loaded by ``simulate -q`` (matplotlib, rich,
  scipy.optimize, scipy.spatial: none should be, without ``--plots``);
* the overhead of every subcommand as issue 19 states it (target for ``simulate`` on 40 × 20:
  0.3 s on a quiet machine): a fresh process runs ``rheosim.cli.main`` (what ``python -m
  rheosim`` and the ``rheosim`` script run), its wall time is measured outside (process start
  to exit) and the time inside ``rheosim.fe.solver.simulate`` (the FE engine; none for most
  commands) is taken off. Both in wall time and in CPU time (user + system, the process's own):
  on a shared machine the CPU figure is the steadier one. Best of ``REPEAT`` runs each. For
  ``fit-shape`` and ``fit-force`` the overhead also holds the fit's own arithmetic outside the
  FE engine (``fit-force --no-check``: no FE run at all), so it is an upper bound there.

Without a writable bytecode cache (``PYTHONDONTWRITEBYTECODE``) every start also compiles
rheosim's own modules (~0.1 s): ``make bench`` runs after ``python -m compileall rheosim``.

Run alone with ``python benchmarks/bench_cli.py`` (``REPEAT=3`` for a quicker look).
"""

from __future__ import annotations

import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "configs" / "clay.yaml"
REPEAT = int(os.environ.get("REPEAT", "7"))
OPTIONAL = ("matplotlib", "rich", "scipy.optimize", "scipy.spatial")
FLOOR = "import numpy, scipy.sparse, scipy.sparse.csgraph, scipy.linalg.lapack, h5py, " \
        "pydantic, typer, yaml"


def _python(code: str) -> str:
    return subprocess.run([sys.executable, "-c", code], check=True, capture_output=True,
                          text=True, cwd=ROOT).stdout.strip()


def _start_seconds() -> float:
    """The interpreter's own start and exit (``python -c pass``, site and the venv included)."""
    best = float("inf")
    for _ in range(REPEAT):
        start = time.perf_counter()
        subprocess.run([sys.executable, "-c", "pass"], check=True, cwd=ROOT)
        best = min(best, time.perf_counter() - start)
    return best


def _import_seconds(statement: str) -> float:
    code = f"import time; t = time.perf_counter(); {statement}; print(time.perf_counter() - t)"
    return min(float(_python(code)) for _ in range(3))


# A fresh process running the CLI's main with rheosim.fe.solver.simulate timed: the hook
# wraps it when the module is first imported (so a command that never imports the engine
# pays nothing for the measurement); at exit it prints the module names loaded and the time
# inside the engine
_TIMED_MAIN = """
import importlib.util, json, sys, time, types
spent = [0.0, 0.0]
def wrap(module):
    inner = module.simulate
    def timed(*args, **kwargs):
        wall, cpu = time.perf_counter(), time.process_time()
        try:
            return inner(*args, **kwargs)
        finally:
            spent[0] += time.perf_counter() - wall
            spent[1] += time.process_time() - cpu
    module.simulate = timed
class Hook:
    def find_spec(self, name, path=None, target=None):
        if name != "rheosim.fe.solver" or self not in sys.meta_path:
            return None
        sys.meta_path.remove(self)
        spec = importlib.util.find_spec(name)
        run = spec.loader.exec_module
        def exec_module(module):
            run(module)
            wrap(module)
        spec.loader.exec_module = exec_module
        return spec
sys.meta_path.insert(0, Hook())
from rheosim.cli import main
sys.argv = ["rheosim", *sys.argv[1:]]
try:
    main()
except SystemExit as exc:
    assert not exc.code, exc.code
loaded = [m for m, v in sys.modules.items() if type(v) is types.ModuleType]
sys.stderr.write("\\n" + json.dumps({"solve": spent, "loaded": loaded}) + "\\n")
"""


def _run_timed(args: list[str]) -> tuple[float, float, float, float, list[str]]:
    """One fresh process: (wall, CPU, engine wall, engine CPU, modules loaded)."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    run = subprocess.run([sys.executable, "-c", _TIMED_MAIN, *args], capture_output=True,
                         text=True, cwd=ROOT, check=False)
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if run.returncode != 0:
        raise RuntimeError(f"rheosim {' '.join(args)}: exit {run.returncode}\n{run.stderr}")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    report = json.loads(run.stderr.strip().splitlines()[-1])
    return wall, cpu, *report["solve"], report["loaded"]


def _overhead(args: list[str], repeat: int) -> dict:
    """Best of ``repeat`` runs of each figure (a busy machine only ever adds time)."""
    runs = [_run_timed(args) for _ in range(repeat)]
    return {"wall": min(r[0] - r[2] for r in runs), "cpu": min(r[1] - r[3] for r in runs),
            "solve": min(r[2] for r in runs), "loaded": runs[-1][4]}


def _cases(tmp: Path) -> list[tuple[str, list[str], int]]:
    """(label, arguments, repeat) of each subcommand, on the clay sample (40 × 20)."""
    out = tmp / "out"
    results, shape, force = tmp / "results.h5", tmp / "shape_fit.yaml", tmp / "force_fit.yaml"
    fits = [str(shape), str(force)]
    return [
        ("--help", ["--help"], REPEAT),
        ("simulate --help", ["simulate", "--help"], REPEAT),
        ("simulate (40 × 20)", ["simulate", str(CONFIG), "-o", str(results), "-q"], REPEAT),
        ("mesh", ["mesh", str(CONFIG), "-o", str(out / "mesh.h5"), "-q"], REPEAT),
        ("export", ["export", str(results), "-o", str(out / "fields"), "-q"], REPEAT),
        ("fit-shape", ["fit-shape", str(CONFIG), "-o", str(shape), "-q"], max(1, REPEAT // 2)),
        ("fit-force --no-check", ["fit-force", str(CONFIG), "-o", str(force), "--shape-fit",
                                  str(shape), "--no-check", "-q"], max(1, REPEAT // 2)),
        ("table", ["table", *fits, "-o", str(out / "fits.csv"), "-q"], REPEAT),
        ("report", ["report", str(results), *fits, "-o", str(out / "report"), "-q"],
         max(1, REPEAT // 2)),
    ]


def main() -> None:
    imports = [("import rheosim.cli + commands.simulate",
                _import_seconds("import rheosim.cli, rheosim.commands.simulate")),
               ("import floor (numpy, scipy, h5py, pydantic, typer, yaml)",
                _import_seconds(FLOOR)),
               ("python -c pass (whole process)", _start_seconds())]
    width = max(len(r[0]) for r in imports)
    for name, seconds in imports:
        print(f"{name:<{width}}  {seconds:7.3f} s")
    print("\noverhead = whole process - time inside rheosim.fe.solver.simulate (best of runs;"
          " target for simulate: 0.3 s on a quiet machine)")
    print(f"{'command':<22} {'wall':>7} {'CPU':>7} {'solve':>7}")
    with tempfile.TemporaryDirectory() as tmp:
        (Path(tmp) / "out").mkdir()
        for label, args, repeat in _cases(Path(tmp)):
            row = _overhead(args, repeat)
            print(f"{label:<22} {row['wall']:7.3f} {row['cpu']:7.3f} {row['solve']:7.3f}",
                  flush=True)
            if label.startswith("simulate ("):
                optional = [m for m in OPTIONAL if m in row["loaded"]]
    print(f"\noptional packages loaded by simulate -q: {', '.join(optional) or 'none'}")


if __name__ == "__main__":
    main()
