"""Which engine a config's material runs on: ``material.strain`` small (the paper's linear
model, Eq. 29) or finite (large deformations), and the commands that need the small one."""

from __future__ import annotations

from rheosim.errors import ConfigError
from rheosim.io.config import LoadedConfig


def is_finite(loaded: LoadedConfig) -> bool:
    """True when the config asks for the finite-strain model (``material.strain: finite``)."""
    return loaded.config.material.strain == "finite"


def refuse_finite_strain(loaded: LoadedConfig, command: str, why: str, remedy: str) -> None:
    """ConfigError naming ``material.strain`` when ``command`` has no finite-strain route:
    ``why`` says what it relies on, ``remedy`` what to run instead."""
    if is_finite(loaded):
        raise ConfigError(f"{loaded.where(('material', 'strain'))}: {command} {why}; {remedy}")


#: Nominal compression (plate depth / height) above which a small-strain run or fit warns: the
#: paper's tests press 25 % (its Eq. 29 is linear in the strain); tpa_large.yaml at 35 % is
#: where the linear fit's force RMSE is ~8 × the finite one's (README, large deformations).
SMALL_STRAIN_WARN = 0.3


def small_strain_warnings(loaded: LoadedConfig, protocol) -> list[str]:
    """A warning when the small-strain model (``material.strain: small``) runs a protocol that
    presses deeper than SMALL_STRAIN_WARN of the body's height (``protocol``:
    rheosim.fe.protocol.Protocol); none for the finite model or force-controlled depths."""
    if is_finite(loaded):
        return []
    height = float(loaded.config.geometry.height)
    depth = float(protocol.deepest_displacement)
    if not (height > 0 and depth > SMALL_STRAIN_WARN * height):
        return []
    return [f"the plate presses {depth * 1e3:.4g} mm into a body {height * 1e3:.4g} mm high "
            f"({100 * depth / height:.0f} % of its height) with the small-strain model "
            "(material.strain: small, the paper's Eq. 29, linear in the strain): past ~30 % "
            "the strain stiffening, the bulging and the growing contact are not in it; set "
            "material.strain: finite (README, 'Large deformations')"]


def finite_laws(material, model, poisson: float) -> tuple:
    """The (loading, unloading) finite-strain laws of a config's material block and its
    parallel model (dual-moduli viscosities c ± α by phase, Eq. 36, like the small engine)."""
    from rheosim.physics.finite_strain import FiniteLaw, Stiffening

    st = material.stiffening
    stiffening = Stiffening(st.law, float(st.w)) if st is not None else Stiffening()
    return (FiniteLaw(model.loading(), poisson, stiffening),
            FiniteLaw(model.unloading(), poisson, stiffening))


def region_materials(material, body, laws: tuple) -> tuple:
    """(loading, unloading) RegionMaterials of a body with regions (rheosim.fe.finite.regions):
    each region's parallel model and γ at finite strain, the config's stiffening law shared
    by all, and ``laws`` (the config's own pair) on the elements no region claims."""
    import numpy as np

    from rheosim.fe.finite.law import LawMaterial
    from rheosim.fe.finite.regions import RegionMaterial

    n = body.mesh.n_elements
    claimed = np.zeros(n, dtype=bool)
    pairs = []
    for r in body.regions:
        claimed[r.elements] = True
        pairs.append((r.elements, finite_laws(material, r.model, r.poisson)))
    rest = np.flatnonzero(~claimed)
    if rest.size:
        pairs.append((rest, laws))
    return tuple(RegionMaterial(tuple((el, LawMaterial(pair[k], body.section))
                                      for el, pair in pairs), n) for k in (0, 1))


def simulate_finite_config(loaded: LoadedConfig, run: tuple, solver, output, progress=None,
                           sink=None, state_sink=None):
    """The finite-strain run of a config (``rheosim.fe.finite.solver.simulate_finite``):
    ``run`` = (body, parallel model, γ, protocol), the config's laws (:func:`finite_laws`),
    ``solver`` options and plate friction. ``sink(j, u)`` receives the stored displacements
    after the run (the engine keeps them; the result then has none, as the small engine's
    streamed runs); ``state_sink(StateOutput)`` the engine's output events as they come."""
    from dataclasses import replace

    import numpy as np

    from rheosim.fe.finite.solver import simulate_finite

    body, model, poisson, protocol = run
    cfg = loaded.config
    laws = finite_laws(cfg.material, model, poisson)
    if body.regions:
        laws = region_materials(cfg.material, body, laws)
    sim = simulate_finite(body, laws, protocol, solver,
                          output, friction=cfg.protocol.plate.friction, progress=progress,
                          state_sink=state_sink)
    if sink is None:
        return sim
    for j, u in enumerate(sim.displacement):
        sink(j, u)
    return replace(sim, displacement=np.zeros((0, *sim.displacement.shape[1:])))
