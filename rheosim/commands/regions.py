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
        if spec.where.group is not None:
            elements = _group(loaded, key, spec.where.group, mesh)
        else:
            elements = elements_in_box(mesh, *spec.where.bounds())
        if elements.size == 0 and spec.where.group is not None:
            raise ConfigError(f"{loaded.where(key)}: the Gmsh physical group "
                              f"{spec.where.group!r} of region {spec.name!r} has no triangle")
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


def _group(loaded: LoadedConfig, key: tuple, name: str, mesh) -> np.ndarray:
    """The triangles of a Gmsh physical group of the config's mesh file (ConfigError naming
    the key when there is no .msh file or no such group)."""
    from rheosim.fe.mesh_io import read_physical_groups

    file = loaded.config.geometry.mesh.file
    if file is None or file.suffix.lower() != ".msh":
        raise ConfigError(f"{loaded.where(key)}: {{group: {name}}} names a Gmsh physical group; "
                          "expected geometry.mesh.file to be a Gmsh .msh file (or give a box "
                          "{x_min, x_max, y_min, y_max})")
    groups = read_physical_groups(loaded.resolve(file))
    if name not in groups:
        known = ", ".join(sorted(groups)) or "none"
        raise ConfigError(f"{loaded.where(key)}: the mesh file has no 2D physical group {name!r}"
                          f" (it has: {known})")
    elements = groups[name]
    if elements.size and elements.max() >= mesh.n_elements:
        raise ConfigError(f"{loaded.where(key)}: the physical group {name!r} does not match "
                          "the mesh's triangles")
    return elements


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
