"""The report's side-by-side of the small- and finite-strain fits of one record (issue 20 §4),
on model_comparison blocks whose verdict is known."""

from __future__ import annotations

import math

from rheosim.commands.report_schedule import strain_comparison_lines


def _block(chi_small: float, chi_finite: float, n: int = 400) -> dict:
    def ic(chi, p):
        return {"chi2": chi, "force_rmse_N": math.sqrt(chi / n) * 0.01, "n_parameters": p,
                "aic": chi + 2 * p, "bic": chi + p * math.log(n)}

    return {"small": ic(chi_small, 4), "finite": ic(chi_finite, 5), "n_samples": n}


def test_finite_strain_preferred_when_it_explains_the_data() -> None:
    text = "\n".join(strain_comparison_lines(_block(11000.0, 410.0),
                                             {"stiffening": {"law": "mooney-rivlin",
                                                             "w": 0.31}}))
    assert "| small strain (Eq. 29) | 4 |" in text
    assert "| finite strain (Mooney–Rivlin, w = 0.3100) | 5 |" in text
    assert "prefer the finite-strain model decisively" in text
    assert "400 samples" in text


def test_small_strain_preferred_when_the_extra_constant_buys_nothing() -> None:
    text = "\n".join(strain_comparison_lines(_block(400.0, 399.5), {}))
    # ΔAIC = 400 + 8 − (399.5 + 10) = −1.5: not decisive either way
    assert "do not separate the models decisively" in text
    assert "neo-Hookean" in text


def test_no_block_no_lines() -> None:
    assert strain_comparison_lines(None, {}) == []
