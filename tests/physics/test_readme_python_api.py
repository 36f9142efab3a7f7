"""The README's "Python API" section runs as written (so the documentation cannot rot)."""

from __future__ import annotations

import re
from pathlib import Path

README = Path(__file__).resolve().parents[2] / "README.md"


def python_api_blocks() -> list[str]:
    text = README.read_text(encoding="utf-8")
    match = re.search(r"^## Python API\s*$(.*?)(?=^## |\Z)", text, flags=re.M | re.S)
    assert match, "README.md has no '## Python API' section"
    return re.findall(r"^```python\n(.*?)^```", match.group(1), flags=re.M | re.S)


def test_python_api_section_covers_the_issue():
    code = "\n".join(python_api_blocks())
    # Building from branches, coefficients, stress for a strain history, ramp–hold stress,
    # residual strain, serial <-> parallel conversion (issue 2, "Must show").
    for name in ("in_parallel(", "constitutive_law(", "stress_response(", "ramp_hold_stress(",
                 "residual_strain(", "to_serial(", "to_parallel("):
        assert name in code, f"README Python API does not show {name}"


def test_python_api_blocks_run(capsys):
    blocks = python_api_blocks()
    assert blocks
    namespace: dict = {"__name__": "readme"}
    for block in blocks:
        exec(compile(block, str(README), "exec"), namespace)  # noqa: S102
    out = capsys.readouterr().out
    assert "residual strain 0.04684" in out
    assert "sweets residual strain 0.21717" in out
