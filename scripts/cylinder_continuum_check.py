"""The continuum g of a bonded cylinder from a 20 × 40 mesh against one from a 40 × 80 mesh.

A gel cylinder (R = 10 mm, H = 20 mm) under a stick platen wider than it, fixed floor: the
Richardson-extrapolated g (``rheosim.fe.extrapolate``, the mesh and two uniform refinements)
of the config's 20 × 40 crossed mesh and of a twice finer one, with the reported uncertainty,
at γ = 0.3 and 0.45. Run ``.venv/bin/python scripts/cylinder_continuum_check.py`` (about a
minute). Measured (2026-12-17): γ = 0.3: 0.0165598 vs 0.0165605 m (4e-5 apart, reported
±7.6e-5); γ = 0.45: 0.0179952 vs 0.0179975 m (1.3e-4 apart, reported ±6.6e-4); the given
20 × 40 mesh alone is 0.11 % and 0.41 % stiffer.
"""

from __future__ import annotations

from rheosim.fe.body import Body
from rheosim.fe.extrapolate import RefinementLevels
from rheosim.fe.mesh import rectangle_mesh
from rheosim.fe.quasistatic import QuasiStatic

R, H = 0.01, 0.02


def main() -> None:
    for gamma in (0.3, 0.45):
        out = []
        for nx, ny in ((20, 40), (40, 80)):
            body = Body(rectangle_mesh(R, H, nx, ny, "crossed"), None, 1000.0, "axisymmetric")
            quasi = QuasiStatic.build(body, 0.05, 0.0, "stick", "fixed")
            push = RefinementLevels.build(quasi, 3).push(gamma)
            out.append(push)
            print(f"γ = {gamma}: {nx} × {ny}: g = {push.g:.7g} m ± {push.g_uncertainty:.2g} "
                  f"(given mesh {push.g_levels[0] / push.g - 1:+.2%})")
        print(f"  coarse vs fine continuum g: {out[0].g / out[1].g - 1:+.1e}")


if __name__ == "__main__":
    main()
