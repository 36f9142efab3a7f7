"""Runs that cannot be carried out, refused before the work: creep steps through the body.

A creep (``force``) step holds the plate force F; the plate sinks as the body creeps. The depth
it reaches by the end of the step is estimated with the 1D creep of the model
(:func:`rheosim.physics.creep.creep_strain`) under the stress F/g, g the plate-force factor of
the mesh (``rheosim.fe.quasistatic``: F = g·σ for a 1D stress σ): a solid creeps to at most
F/(g·E_s), a fluid (no parallel spring) without bound. A step whose estimate passes
:data:`DEPTH_LIMIT` of the body height is refused with the key, the estimate and the remedy;
during the run the plate passing the floor stops it (``rheosim.fe.solver``).
"""

from __future__ import annotations

from math import isfinite

from rheosim.errors import ConfigError
from rheosim.io.config import LoadedConfig

#: a creep step may reach at most this fraction of the body height (estimated before the run)
DEPTH_LIMIT = 0.9


def check_creep_depth(loaded: LoadedConfig, protocol, body, model, poisson: float) -> None:
    """ConfigError naming the step when a force step would push the plate (estimated) deeper
    than DEPTH_LIMIT of the body height (m); ``body``: the run's rheosim.fe.body.Body."""
    if all(p.kind != "force" for p in protocol.phases) or body.regions:
        return  # regions: no one g; the run stops a plate that passes the floor (fe.solver)
    from rheosim.fe.quasistatic import QuasiStatic
    from rheosim.physics.creep import creep_strain

    g = QuasiStatic.for_protocol(body, protocol).plate_force_factor(poisson)
    height = body.height
    starts = protocol.phase_start_displacements()
    depth = 0.0
    for i, (ph, d0) in enumerate(zip(protocol.phases, starts, strict=True)):
        start = float(d0) if isfinite(d0) else depth
        if ph.kind == "force":
            sink = creep_strain(model, ph.plate_force / g, ph.duration)
            depth = max(start, 0.0) + sink
            if not depth <= DEPTH_LIMIT * height:
                key = ("protocol", "steps", i, "force")
                raise ConfigError(
                    f"{loaded.where(key)}: {ph.plate_force:g} N held for {ph.duration:g} s would "
                    f"push the plate ~{depth:.3g} m deep (1D creep of the model under F/g, g = "
                    f"{g:.4g} m), beyond {DEPTH_LIMIT:.0%} of the body height ({height:g} m); "
                    "expected a force the body can carry (N: rheosim reads SI) or a shorter time")
        elif ph.is_displacement_controlled:
            depth = ph.end_displacement(start)
        else:
            break  # released: only releases follow
