"""1D spring–dashpot models of Wang & Hirai §II–III (no meshes, files or CLI here).

* :mod:`~rheosim.physics.models` — ``ParallelModel``, ``SerialModel`` (frozen, validated, SI).
* :mod:`~rheosim.physics.elements` — basic elements (Eq. 1), transfer functions, builders.
* :mod:`~rheosim.physics.constitutive` — closed-form coefficients (Eqs. 5-19).
* :mod:`~rheosim.physics.conversion` — serial ↔ parallel equivalents.
* :mod:`~rheosim.physics.response` — stress for sampled strain, relaxation modulus, creep.
* :mod:`~rheosim.physics.ramp_hold` — Eqs. 20, 21, 28, residual strain (Eq. 27, dual-moduli),
  stress-free recovery curve.
"""

from rheosim.physics.constitutive import ConstitutiveLaw, constitutive_law
from rheosim.physics.conversion import to_parallel, to_serial
from rheosim.physics.elements import (
    dashpot,
    in_parallel,
    in_series,
    kelvin,
    maxwell,
    parallel_type1,
    parallel_type2,
    serial_type1,
    serial_type2,
    spring,
    transfer_function,
)
from rheosim.physics.models import ParallelModel, SerialModel
from rheosim.physics.ramp_hold import (
    ramp_hold_stress,
    ramp_hold_stress_integral,
    recovery_strain,
    residual_strain,
)
from rheosim.physics.response import relaxation_modulus, strain_response, stress_response

__all__ = [
    "ConstitutiveLaw", "ParallelModel", "SerialModel", "constitutive_law", "dashpot",
    "in_parallel", "in_series", "kelvin", "maxwell", "parallel_type1", "parallel_type2",
    "ramp_hold_stress", "ramp_hold_stress_integral", "recovery_strain", "relaxation_modulus",
    "residual_strain", "serial_type1", "serial_type2", "spring", "strain_response",
    "stress_response", "to_parallel", "to_serial", "transfer_function",
]
