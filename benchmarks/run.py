"""``make bench``: performance figures of the FE engine and the fits (printed, never asserted).

Each benchmark module has a ``main()`` that prints its own table. Run one alone with
``python benchmarks/bench_fe.py`` or ``python benchmarks/bench_fit.py``.
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent


def _load(name: str):
    spec = importlib.util.spec_from_file_location(name, HERE / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    assert spec.loader is not None
    spec.loader.exec_module(module)
    return module


def main() -> int:
    for name in ("bench_cli", "bench_fe", "bench_fit", "bench_schedule", "bench_schedule_fit",
                 "bench_sections", "bench_finite_law", "bench_finite_fe", "bench_finite_tolerance"):
        print(f"\n=== {name} ===", flush=True)
        _load(name).main()
    return 0


if __name__ == "__main__":
    sys.exit(main())
