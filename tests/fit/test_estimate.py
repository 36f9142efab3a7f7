"""The one estimate type of every fit (``rheosim.fit.estimate``) and the one RMSE
(``rheosim.fit.stats.rmse``): round trips, the interval rule, a hand-computed RMSE."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rheosim.fit.estimate import (
    Z95,
    Estimate,
    FieldError,
    from_arrays,
    from_block,
    parameter_unit,
    to_block,
)
from rheosim.fit.stats import RMSE_NAMES, rmse


@pytest.mark.parametrize("e", [
    Estimate(1.5e4, 12.0, (1.4e4, 1.6e4), "Pa"),
    Estimate(0.42, None, None, ""),           # no SE, no interval, dimensionless
    Estimate(3.0e5, math.inf, (0.0, math.inf), "Pa·s"),  # an unidentified parameter
    Estimate(2.5, 0.1, None, "N·s"),          # SE without an interval (dual α, TPA figures)
])
def test_round_trip(e: Estimate) -> None:
    d = e.to_dict()
    assert set(d) == {"value", "standard_error", "ci95"} | ({"unit"} if e.unit else set())
    assert Estimate.from_dict(d, e.unit) == e
    assert all(type(v) in (float, list, str, type(None)) for v in d.values())


def test_malformed_names_the_field() -> None:
    with pytest.raises(FieldError) as err:
        Estimate.from_dict({"value": 1.0, "ci95": "wide"})
    assert err.value.field == "ci95"
    with pytest.raises(FieldError) as err:
        Estimate.from_dict({"value": 1.0, "standard_error": "big"})
    assert err.value.field == "standard_error"
    with pytest.raises(FieldError):
        Estimate.from_dict([1.0])


def test_arrays_and_blocks() -> None:
    est = from_arrays(("E1", "c1", "c_d"), np.array([1e4, 2e5, 3e3]), np.array([1e2, 2e3, 3e1]),
                      np.array([9e3, 1.9e5, 2.9e3]), np.array([1.1e4, 2.1e5, 3.1e3]))
    assert [e.unit for e in est.values()] == ["Pa", "Pa·s", "Pa·s"]
    assert est["c1"] == Estimate(2e5, 2e3, (1.9e5, 2.1e5), "Pa·s")
    assert from_block(to_block(est)) == est
    assert parameter_unit("alpha2") == "Pa·s" and parameter_unit("E_s") == "Pa"


def test_normal_interval() -> None:
    e = Estimate.normal(0.45, 0.03, 0.04, "1")
    half = Z95 * 0.05  # √(0.03² + 0.04²) = 0.05
    assert e.ci95 == pytest.approx((0.45 - half, 0.45 + half), rel=1e-15)
    assert Estimate.normal(1.0, None).ci95 is None


def test_rmse_by_hand() -> None:
    model, data = [1.0, 2.0, 3.0, 4.0], [1.5, 2.0, 2.0, 4.0]
    # residuals −0.5, 0, 1, 0: mean square (0.25 + 1)/4 = 0.3125
    assert rmse(model, data) == pytest.approx(math.sqrt(0.3125), rel=1e-15)
    assert rmse(np.array([-0.5, 0.0, 1.0, 0.0])) == rmse(model, data)
    assert math.isnan(rmse([]))
    assert RMSE_NAMES["force-fit"] == "force RMSE over the fitted samples"
