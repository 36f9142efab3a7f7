"""material.strain: finite reaches only the commands that have a finite-strain route; the
others refuse it in one line naming the key (exit 2), never running the small-strain model."""

from __future__ import annotations

from pathlib import Path

from .conftest import TINY, edited, invoke


def _finite(config: Path) -> Path:
    return edited(config, "  density: 1800.0", "  strain: finite\n  density: 1800.0")


def test_fit_shape_refuses_finite_strain(clay_copy: Path, tmp_path: Path) -> None:
    code, err = invoke(["fit-shape", _finite(clay_copy), "-o", tmp_path / "s.yaml", *TINY])
    assert code == 2, err
    assert "material.strain" in err and "Eqs. 31-34" in err and ":14:" in err, err
    assert not (tmp_path / "s.yaml").exists()
