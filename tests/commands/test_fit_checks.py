"""The status rules of rheosim.commands.fit_checks.fit_quality on hand-made FitFacts: a layer
at the top of the relaxation-time search whose viscosity's interval is open above is a spring
over the record (an answer, not a poor fit); at the bottom, or with a closed interval, the
bound stays a reason."""

from __future__ import annotations

import numpy as np

from rheosim.commands.fit_checks import FitFacts, fit_quality

TIMES = np.linspace(0.0, 25.0, 251)          # 10 Hz: the search is 0.1 s to 25,000 s


def facts(taus, open_above=(), ses=None) -> FitFacts:
    E = np.array([1.0e4, 4.0e4])
    values = np.concatenate([E, E * np.asarray(taus)])
    ses = np.array([50.0, 200.0, 1e12, 1e3]) if ses is None else np.asarray(ses)
    return FitFacts(names=("E1", "E2", "c1", "c2"), values=values, ses=ses,
                    taus=np.asarray(taus, float), rmse={"force": 0.01}, noise={"force": 0.01},
                    r2={"force": 0.99}, converged=True, stop="gradient", n_starts=8,
                    n_reached=8, condition=1e3, times=TIMES, open_above=tuple(open_above))


def test_a_spring_layer_with_its_viscosity_open_above_is_ok() -> None:
    _, reasons = fit_quality(facts([25000.0, 2.0], open_above=("c1",)), None)
    assert reasons == []


def test_a_layer_at_the_top_with_a_closed_interval_is_poor() -> None:
    _, reasons = fit_quality(facts([25000.0, 2.0]), None)
    assert any("τ1" in r and "upper bound" in r for r in reasons), reasons
    assert any(r.startswith("c1: standard error") for r in reasons), reasons


def test_a_layer_at_the_bottom_stays_poor_whatever_its_interval() -> None:
    _, reasons = fit_quality(facts([2.0, 0.1], open_above=("E2", "c2"),
                                   ses=[50.0, 200.0, 1e3, 1e3]), None)
    assert any("τ2" in r and "lower bound" in r for r in reasons), reasons


def test_a_spring_layer_too_precise_for_the_box_stays_poor() -> None:
    """At τ1 = 25,000 s a layer still relaxes by 25/25,000 = 0.1 % over the record: 10 Pa of
    E1 = 10 kPa, which the data see when SE(E1) is 2.7 Pa (a 0.1 %-noise, 500 Hz TPA)."""
    precise = facts([25000.0, 2.0], open_above=("c1",), ses=[2.7, 2.6, 1e12, 7.0])
    _, reasons = fit_quality(precise, None)
    assert any("τ1" in r and "upper bound" in r for r in reasons), reasons


def test_a_vanishing_layer_at_the_top_is_not_a_spring() -> None:
    """One-layer data fitted with two: layer 1 runs to the top with E1 = 0.9 Pa, its interval
    [0, ∞) — a layer the data do not need, not a spring: the bound stays a reason."""
    vanishing = facts([25000.0, 2.0], open_above=("E1", "c1"), ses=[1e3, 200.0, 1e12, 1e3])
    vanishing = FitFacts(**{**vanishing.__dict__,
                            "values": np.array([0.9, 4.0e4, 0.9 * 25000.0, 8.0e4])})
    _, reasons = fit_quality(vanishing, None)
    assert any("τ1" in r and "upper bound" in r for r in reasons), reasons
