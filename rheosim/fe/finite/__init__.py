"""Finite-strain FE engine (issue 20 §1): total-Lagrangian linear triangles, Newton steps of
adaptive BDF2, unilateral contact with the plate in the deformed configuration."""

from rheosim.fe.finite.solver import simulate_finite

__all__ = ["simulate_finite"]
