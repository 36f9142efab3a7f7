"""Config material regions → the body's :class:`rheosim.fe.body.Region` values, checked on
the mesh: a region that selects no element, or elements another region already claims, is a
one-line ConfigError naming the file, line and key; and the refusal of commands that need one
material on the whole body."""

from __future__ import annotations

import numpy as np

from rheosim.errors import ConfigError
from rheosim.io.config import LoadedConfig, branches_model


def build_regions(loaded: LoadedConfig, mesh) -> tuple:
    """The config's ``material.regions`` on the mesh, as ``Region`` values (empty: none)."""
    from rheosim.fe.body import Region, elements_in_box

    specs = loaded.config.material.regions or ()
    owner = np.full(mesh.n_elements, -1)
    out = []
    for k, spec in enumerate(specs):
        key = ("material", "regions", k, "where")
        elements = elements_in_box(mesh, *spec.where.bounds())
        if elements.size == 0:
            x0, y0, x1, y1 = mesh.bounding_box
            raise ConfigError(
                f"{loaded.where(key)}: region {spec.name!r} selects no element (no centroid in "
                f"the box); the body spans x = {x0:g}..{x1:g} m, y = {y0:g}..{y1:g} m")
        taken = owner[elements]
        if (taken >= 0).any():
            other = specs[int(taken[taken >= 0][0])].name
            raise ConfigError(
                f"{loaded.where(key)}: region {spec.name!r} overlaps region {other!r} "
                f"({int((taken >= 0).sum())} elements in both boxes); expected disjoint regions")
        owner[elements] = k
        out.append(Region(spec.name, elements, branches_model(spec.branches), spec.poisson,
                          spec.density))
    return tuple(out)


def refuse_regions(loaded: LoadedConfig, command: str, remedy: str = "") -> None:
    """ConfigError when the config has material regions: ``command`` relies on the quasi-static
    shortcuts (one material, one γ, one relaxation structure on the whole body); ``remedy``
    is appended to the message."""
    if loaded.config.material.regions:
        raise ConfigError(
            f"{loaded.where(('material', 'regions'))}: {command} needs one material on the "
            "whole body (its quasi-static shortcuts: v̂, g, Eq. 34); a body with regions needs "
            "the FE-in-the-loop route" + remedy)


def region_attrs(body) -> tuple:
    """The body's regions as results-file dicts (``rheosim.io.results.Results.regions``)."""
    return tuple({"name": r.name, "elements": r.elements, "E": list(r.model.E),
                  "c": list(r.model.c), "alpha": list(r.model.alpha),
                  "dashpot": r.model.dashpot, "dashpot_alpha": r.model.dashpot_alpha,
                  "spring": r.model.spring, "poisson": r.poisson, "density": r.density}
                 for r in body.regions)
