"""Continuum reference fields for the fit tests: g and the unit push field v̂ at boundary markers.

Data "without any mesh error" for the tests of ``rheosim.fit`` (issue: fits that give the
specimen's constants, not the mesh's). For each case (block, plate, contact, floor, γ) the
quasi-static push is solved on a mesh family that the fits never use — a 96 × 32-type crossed
grid and its two nested uniform refinements, up to ~197,000 dofs — and extrapolated to h → 0
with ``rheosim.fe.extrapolate.richardson`` (the h^1 and h^2 terms eliminated); the remaining
uncertainty (two-term vs first-order estimate) is stored beside every value. The fits' own
meshes (e.g. 40 × 20 and its refinements) are four to sixteen times coarser, so a test that
recovers the truth from these fields checks the fit's extrapolation against an independent,
much finer one.

Run ``.venv/bin/python scripts/make_continuum_reference.py`` from the repository root (about
2 minutes per case on 2 cores); it rewrites ``tests/data/continuum_<case>.npz``.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

from rheosim.fe.body import Body
from rheosim.fe.extrapolate import RefinementLevels
from rheosim.fe.grid import plate_edges
from rheosim.fe.mesh import rectangle_mesh
from rheosim.fe.quasistatic import QuasiStatic

ROOT = Path(__file__).resolve().parents[1]

#: name: width, height, thickness (m), plate width, plate centre (m), contact, floor, γ, base nx, ny
CASES = {
    "clay": (0.06, 0.02, 0.03, 0.02, 0.03, "stick", "fixed", 0.2902, 96, 32),
    "gel42": (0.06, 0.02, 0.03, 0.02, 0.03, "stick", "fixed", 0.42, 96, 32),
    "sweets": (0.06, 0.02, 0.03, 0.02, 0.03, "stick", "fixed", 0.3353, 96, 32),
    "offset_slip": (0.05, 0.025, 0.02, 0.015, 0.022, "slip", "rollers", 0.36, 80, 40),
}


def boundary_markers(width: float, height: float) -> np.ndarray:
    """Marker positions on the outline (m): 25 on the top surface, 6 on each side."""
    top = np.column_stack([np.linspace(0.04 * width, 0.96 * width, 25), np.full(25, height)])
    ys = np.linspace(0.1 * height, 0.9 * height, 6)
    left = np.column_stack([np.zeros(6), ys])
    right = np.column_stack([np.full(6, width), ys])
    return np.vstack([top, left, right])


def make(name: str) -> None:
    W, H, T, pw, pc, contact, floor, gamma, nx, ny = CASES[name]
    t0 = time.perf_counter()
    mesh = rectangle_mesh(W, H, nx, ny, "crossed", x_breaks=plate_edges(pw, pc))
    quasi = QuasiStatic.build(Body(mesh, T, 1000.0), pw, pc, contact, floor)
    levels = RefinementLevels.build(quasi, 3)
    points = boundary_markers(W, H)
    cp = levels.push(gamma, points)
    np.savez(ROOT / "tests" / "data" / f"continuum_{name}.npz",
             geometry=np.array([W, H, T, pw, pc]), contact=contact, floor=floor,
             poisson=gamma, g=cp.g, g_uncertainty=cp.g_uncertainty,
             g_levels=np.array(cp.g_levels), points=points, field=cp.field,
             field_uncertainty=cp.field_uncertainty, base=np.array([nx, ny]))
    print(f"{name}: g = {cp.g:.6g} m ± {cp.g_uncertainty / cp.g:.1e} (rel), levels "
          f"{[f'{v:.6g}' for v in cp.g_levels]}, field uncertainty max "
          f"{cp.field_uncertainty.max():.1e}, {time.perf_counter() - t0:.0f} s")


def main(names: list[str]) -> int:
    for name in names or list(CASES):
        make(name)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
