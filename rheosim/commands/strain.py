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
