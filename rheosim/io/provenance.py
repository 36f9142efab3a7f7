"""Provenance of every output: the config as run, the ``--set`` overrides, the input files.

Recorded in every results file (HDF5 root attributes), fit file (``fit.provenance``) and report:

* ``config_file`` and ``config_file_sha256``: the YAML file as written;
* ``overrides``: the ``--set KEY=VALUE`` strings, in order; ``material_file``: ``--material``;
* ``effective_config``: the validated config after overrides (and ``--material``), all defaults
  filled in, and ``effective_config_sha256`` of its canonical JSON;
* ``inputs``: SHA-256 of every file read (config, mesh, experiment data, fit files);
* ``data_import``: how each experiment record was read (instrument, columns, units, encoding,
  delimiter; contact, tare, trigger and sign: :mod:`rheosim.io.contact`);
* ``experiment_id``: a digest of what defines the experiment — geometry (without the mesh),
  protocol, ``experiment.final_time`` and the *content* of the force and marker files. Files from
  the same experiment share it whatever their mesh, solver or fit options, so ``report`` can
  refuse a results file and fit files of different experiments.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

from rheosim.io.config import LoadedConfig


def file_sha256(path: Path | str) -> str:
    """SHA-256 of a file's bytes (hex); '' if it cannot be read."""
    digest = hashlib.sha256()
    try:
        with open(path, "rb") as handle:
            for block in iter(lambda: handle.read(1 << 20), b""):
                digest.update(block)
    except OSError:
        return ""
    return digest.hexdigest()


def _canonical_sha(data) -> str:
    return hashlib.sha256(json.dumps(data, sort_keys=True, separators=(",", ":"),
                                     default=str).encode()).hexdigest()


def effective_config(loaded: LoadedConfig) -> dict:
    """The config as run: validated, overrides applied, defaults filled in (JSON types)."""
    return loaded.config.model_dump(mode="json", exclude_none=True)


def experiment_id(loaded: LoadedConfig) -> str:
    """16 hex digits identifying the experiment (see the module docstring)."""
    cfg = effective_config(loaded)
    geometry = {k: v for k, v in cfg["geometry"].items() if k != "mesh"}
    exp = loaded.config.experiment
    data = {}
    if exp is not None:
        for key in ("force", "markers"):
            p = getattr(exp, key)
            data[key] = file_sha256(loaded.resolve(p)) if p is not None else None
        data["final_time"] = exp.final_time
    return _canonical_sha({"geometry": geometry, "protocol": cfg["protocol"],
                           "experiment": data})[:16]


def provenance(loaded: LoadedConfig, inputs: list[Path]) -> dict:
    """The provenance block of an output (plain types, for YAML and JSON)."""
    eff = effective_config(loaded)
    return {
        "config_file": str(loaded.path),
        "config_file_sha256": hashlib.sha256(loaded.text.encode()).hexdigest(),
        "overrides": list(loaded.overrides),
        "material_file": str(loaded.material_file) if loaded.material_file else None,
        "experiment_id": experiment_id(loaded),
        "effective_config_sha256": _canonical_sha(eff),
        "inputs": {str(p): file_sha256(p) for p in dict.fromkeys(inputs)},
        "effective_config": eff,
        "data_import": loaded.derived.get("data_import", {}),
    }


def hdf5_attrs(loaded: LoadedConfig, inputs: list[Path]) -> dict[str, str]:
    """Root attributes of a results file: ``config`` is the effective config (YAML text)."""
    import yaml

    prov = provenance(loaded, inputs)
    eff = prov.pop("effective_config")
    return {"config": yaml.safe_dump(eff, sort_keys=False, allow_unicode=True),
            "config_text": loaded.text, "overrides": json.dumps(prov["overrides"]),
            "experiment_id": prov["experiment_id"],
            "effective_config_sha256": prov["effective_config_sha256"],
            "provenance": json.dumps(prov)}
