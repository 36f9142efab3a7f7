"""Size of a run, estimated from the config before any work, and refused when too large.

The estimate (bytes) of an FE run on a structured mesh, calibrated on this machine against the
growth of the peak resident memory of ``simulate`` (40×20, 120×40 and 240×80 meshes: 0.90,
1.08 and 0.95 of the measured 62, 132 and 569 MB)::

    40 MB + 3 kB · n_dof + 8 B · n_dof · (bandwidth + 1)      matrices and the banded factor
          + 25 B · n_steps                                   time, force, output flags
          + 16 B · n_nodes · n_out                            displacements (unless streamed)

with the RCM half bandwidth ≈ 4 (min(nx, ny) + 1) for the crossed pattern (2 (…) + 2 otherwise).
Displacements larger than :func:`stream_bytes` are streamed into the HDF5 file instead of held.
Limits: the memory limit is half the machine's RAM (``RHEOSIM_MAX_MEMORY_MB`` sets another),
at most :data:`MAX_STEPS` time steps and :data:`MAX_HOURS` hours of stepping (estimated;
``RHEOSIM_MAX_HOURS`` sets another), at most :data:`MAX_FORCE_GRID` samples of
``solver.force_interval``, and a results file must fit on its disk.

Adaptive runs are estimated from what makes their steps small: a sine step takes ~100 steps a
cycle (BDF2 at rtol 1e-5: a local error (hω)³/12 of 1e-5 is hω ≈ 0.05; ∝ rtol^(-1/3)), a
tabulated path ~20 steps a knot, any phase ~150 steps (the paper's test takes ~120-150).
"""

from __future__ import annotations

import os
import shutil
from dataclasses import dataclass
from math import ceil
from pathlib import Path

from rheosim.errors import ConfigError
from rheosim.io.config import LoadedConfig

MAX_STEPS = 20_000_000
MAX_HOURS = 4.0  # estimated stepping time (RHEOSIM_MAX_HOURS)
MAX_FORCE_GRID = 50_000_000  # samples of /force_grid (solver.force_interval): 800 MB
#: Adaptive runs: steps a phase, a sine cycle (at rtol 1e-5) and a tabulated path's knot.
STEPS_PER_PHASE, STEPS_PER_CYCLE, STEPS_PER_KNOT = 150, 100, 20
#: Adaptive runs: accepted steps per phase, generously (the paper's test takes ~120-150 a phase).
ADAPTIVE_STEPS_PER_PHASE = 2_000
_MB = 2**20


@dataclass(frozen=True)
class RunSize:
    """The estimated size of one FE run."""

    n_nodes: int
    n_steps: int
    n_out: int
    memory: float  # bytes, displacements included unless streamed
    displacement: float  # bytes of all stored displacements
    streamed: bool
    seconds: float  # a lower bound of the stepping time (README's per-step figures)
    steps_estimate: int = 0  # time steps expected (adaptive: the estimate of the docstring)
    force_grid: int = 0  # samples of /force_grid
    states: float = 0.0  # bytes of the finite-strain states the results file stores


def _megabytes_from_env(name: str) -> float | None:
    """Bytes from an environment variable in MB (None when unset; ConfigError when not a number)."""
    env = os.environ.get(name)
    if not env:
        return None
    try:
        return float(env) * _MB
    except ValueError:
        raise ConfigError(f"{name}={env[:30]!r}: expected a number of megabytes") from None


def memory_limit() -> float:
    """Bytes a run may use: RHEOSIM_MAX_MEMORY_MB, else half the physical memory."""
    env = _megabytes_from_env("RHEOSIM_MAX_MEMORY_MB")
    if env is not None:
        return env
    try:
        return 0.5 * os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return 8.0 * 2**30


def stream_bytes() -> float:
    """Displacements above this size are streamed to the file (RHEOSIM_STREAM_MB, else 256 MB
    or a quarter of the memory limit, whichever is smaller)."""
    env = _megabytes_from_env("RHEOSIM_STREAM_MB")
    if env is not None:
        return env
    return min(256.0 * _MB, memory_limit() / 4)


def _max_hours() -> float:
    env = os.environ.get("RHEOSIM_MAX_HOURS")
    if not env:
        return MAX_HOURS
    try:
        return float(env)
    except ValueError:
        raise ConfigError(f"RHEOSIM_MAX_HOURS={env[:30]!r}: expected a number of hours") from None


def _phase_steps(phase, rtol: float) -> float:
    """Accepted steps an error-controlled phase is expected to take (module docstring)."""
    n, path = float(STEPS_PER_PHASE), phase.plate_path
    if path is not None and path.is_sine:
        n += STEPS_PER_CYCLE * (1e-5 / rtol) ** (1.0 / 3.0) * path.frequency * phase.duration
    elif path is not None:
        n += STEPS_PER_KNOT * len(path.times)
    return n


def adaptive_steps(protocol, rtol: float) -> int:
    """Accepted steps an error-controlled run is expected to take (module docstring)."""
    return int(min(sum(_phase_steps(ph, rtol) for ph in protocol.phases), 1e18))


def _grid(loaded: LoadedConfig, n_nodes: int | None) -> tuple[int, int]:
    """(n_nodes, half bandwidth) from the config's grid, or from a read mesh's node count."""
    m = loaded.config.geometry.mesh
    if n_nodes is None and m.nx is not None and m.ny is not None:
        crossed = m.pattern == "crossed"
        n_nodes = (m.nx + 1) * (m.ny + 1) + (m.nx * m.ny if crossed else 0)
        low = min(m.nx, m.ny) + 1
        return n_nodes, 4 * low if crossed else 2 * low + 2
    n = int(n_nodes or 0)
    return n, int(4 * n**0.5) + 4  # a square-ish unstructured mesh


def estimate(loaded: LoadedConfig, n_nodes: int | None = None, steps: bool = True,
             solve: bool = True, refine: int = 0) -> RunSize:
    """The size of the config's FE run (``steps=False``: a quasi-static solve, no stepping;
    ``solve=False``: only the mesh, ~1.5 kB per node).

    ``streamed`` says whether ``simulate`` streams the displacements; the FE re-simulation of
    ``fit-force`` keeps none, so the estimate is an upper bound there.
    """
    cfg = loaded.config
    n, band = _grid(loaded, n_nodes)
    # ``refine`` uniform refinements (the continuum fits' finest level): nodes × 4, band × 2 each
    n, band = n * 4**refine, band * 2**refine
    n_dof = 2 * n
    n_steps = n_out = expected = grid = 0
    if steps:
        from rheosim.commands.protocol import build_protocol

        protocol, dt = build_protocol(loaded), cfg.solver.dt
        phases = [ph.duration for ph in protocol.phases]
        if dt is None:  # adaptive: a few hundred steps a phase; shapes on the output grid
            expected = adaptive_steps(protocol, cfg.solver.rtol)
            n_steps = max(ADAPTIVE_STEPS_PER_PHASE * len(phases), expected)
            n_out = int(min(ceil(protocol.total_time / cfg.solver.output_interval), 1e18)) + 2
        else:
            n_steps = int(min(sum(max(1, ceil(d / dt - 1e-9)) for d in phases), 1e18))
            every = max(1, int(min(round(cfg.solver.output_interval / dt), 1e18)))
            # shapes on the output grid (dense output between steps when it is finer)
            n_out = max(n_steps // every + 2,
                        int(min(ceil(protocol.total_time / cfg.solver.output_interval), 1e18)) + 2)
            expected = n_steps
        if cfg.solver.force_interval is not None:
            grid = int(min(protocol.total_time / cfg.solver.force_interval, 1e18)) + 1
    disp = 16.0 * n * n_out
    streamed = disp > stream_bytes()
    memory = 40 * _MB + (3e3 * n_dof + 8.0 * n_dof * (band + 1) if solve else 1.5e3 * n)
    memory += 25.0 * n_steps + 48.0 * grid + 24.0 * n_out  # the force and output grids' times
    memory += 0.0 if streamed else disp
    seconds = expected * 5.3e-9 * max(n_dof, 1) ** 1.34
    return RunSize(n, n_steps, n_out, memory, disp, streamed, seconds, expected, grid,
                   _state_bytes(cfg.material, n, n_out))


def _state_bytes(material, n_nodes: int, n_out: int) -> float:
    """Bytes of /internal_state and /dashpot_strain_rate of a finite-strain run: ~2 triangles
    a node (structured patterns), 4 numbers a Maxwell branch and 4 (+ 4 of rate) for the
    dashpot, per stored output (0 at small strain: its stresses are rebuilt from strains)."""
    if material.strain != "finite":
        return 0.0
    from rheosim.io.config import material_model

    model = material_model(material)
    per_element = 4 * model.n + (8 if model.dashpot > 0 else 0)
    return 8.0 * 2 * n_nodes * n_out * per_element


def _check_steps(loaded: LoadedConfig, size: RunSize) -> None:
    """Refuse runs of too many steps, too long a stepping time or too fine a force grid, naming
    the key to change."""
    from rheosim.commands.protocol import build_protocol

    cfg, where = loaded.config, loaded.where
    protocol = build_protocol(loaded)
    end, dt, hours = protocol.total_time, cfg.solver.dt, size.seconds / 3600
    if dt is None:
        key = _longest_phase_key(loaded, protocol)
        what = (f"~{size.steps_estimate:,} error-controlled time steps (estimated for the "
                f"protocol's {end:g} s: {len(protocol.phases)} phases"
                + (", sine cycles" if any(p.plate_path is not None and p.plate_path.is_sine
                                          for p in protocol.phases) else "") + ")")
        fix = f"expected a shorter protocol (e.g. fewer cycles at {key}) or a looser solver.rtol"
        head = where(key) if key[0] == "protocol" else where(("solver", "rtol"))
    else:
        what = f"{size.n_steps:,} time steps (the protocol's {end:g} s / dt = {dt:g} s)"
        fix, head = "expected a larger dt", where(("solver", "dt"))
    if size.steps_estimate > MAX_STEPS:
        raise ConfigError(f"{head}: {what} exceed the limit of {MAX_STEPS:,}; {fix} (stepping "
                          f"alone would take at least ~{hours:.3g} h)")
    if hours > _max_hours():
        raise ConfigError(f"{head}: {what} would take at least ~{hours:.3g} h of stepping, over "
                          f"the limit of {_max_hours():g} h (RHEOSIM_MAX_HOURS); {fix} or a "
                          "coarser mesh")
    if size.n_out > MAX_STEPS:
        raise ConfigError(f"{where(('solver', 'output_interval'))}: output_interval = "
                          f"{cfg.solver.output_interval:g} s gives {size.n_out:,} stored shapes "
                          f"over the protocol's {end:g} s, over the limit of {MAX_STEPS:,}; "
                          "expected a longer output_interval (e.g. 1 s)")
    if size.force_grid > MAX_FORCE_GRID:
        raise ConfigError(f"{where(('solver', 'force_interval'))}: force_interval = "
                          f"{cfg.solver.force_interval:g} s gives {size.force_grid:,} force "
                          f"samples over the protocol's {end:g} s, over the limit of "
                          f"{MAX_FORCE_GRID:,}; expected the measured sampling interval (e.g. "
                          "0.01 s)")


def _longest_phase_key(loaded: LoadedConfig, protocol) -> tuple:
    """The YAML key of the step that takes the most adaptive steps (a sine's cycles)."""
    if not loaded.config.protocol.is_schedule:
        return ("solver", "rtol")
    counts = [_phase_steps(ph, loaded.config.solver.rtol) for ph in protocol.phases]
    i = max(range(len(counts)), key=counts.__getitem__)
    step = loaded.config.protocol.steps[i]
    return ("protocol", "steps", i, "sine", "cycles") if step.sine is not None \
        else ("protocol", "steps", i)


def _fmt_bytes(b: float) -> str:
    return f"{b / 2**30:.3g} GB" if b >= 2**30 else f"{b / _MB:.3g} MB"


def check_run_size(loaded: LoadedConfig, n_nodes: int | None = None, steps: bool = True,
                   output: Path | str | None = None, solve: bool = True,
                   refine: int = 0) -> RunSize:
    """Refuse (ConfigError naming the keys and the estimate) a run too large to finish.

    ``output``: the results file, whose folder must have room for the displacements.
    ``refine``: the solve is on the mesh refined that many times (``fit.mesh: continuum``).
    """
    size = estimate(loaded, n_nodes, steps and solve, solve, refine)
    where = loaded.where
    mesh_keys = (where(("geometry", "mesh", "nx")) + " × ny" if n_nodes is None
                 else where(("geometry", "mesh", "file")))
    if steps:
        _check_steps(loaded, size)
    limit = memory_limit()
    if size.memory > limit:
        what = "" if size.streamed or not steps else (
            f", {_fmt_bytes(size.displacement)} of them displacements "
            f"({size.n_out:,} outputs: solver.output_interval)")
        raise ConfigError(
            f"{mesh_keys}: the run needs ~{_fmt_bytes(size.memory)} of memory for "
            f"{size.n_nodes:,} nodes{what}; the limit is {_fmt_bytes(limit)} (half the RAM, or "
            "RHEOSIM_MAX_MEMORY_MB); expected a coarser mesh"
            + (f" (fit.mesh: continuum solves on {refine} uniform refinements of it; "
               "fit.mesh: as-given does not)" if refine else ""))
    if output is not None and steps:
        folder = Path(output).resolve().parent
        while not folder.exists():
            folder = folder.parent
        free = shutil.disk_usage(folder).free
        if size.displacement + size.states > free:
            states = " and their finite-strain states" if size.states else ""
            raise ConfigError(
                f"{where(('solver', 'output_interval'))}: {size.n_out:,} stored shapes of "
                f"{size.n_nodes:,} nodes{states} need "
                f"~{_fmt_bytes(size.displacement + size.states)}, but {folder} has "
                f"{_fmt_bytes(free)} free; expected a longer output_interval or a coarser mesh")
    return size
