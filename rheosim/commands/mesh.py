"""``rheosim mesh``: the mesh of a config as an HDF5 mesh file (+ a PNG)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from rheosim.commands.common import (
    Summary,
    build_mesh,
    check_mesh_size,
    fmt,
    input_files,
    stamp_h5,
)
from rheosim.commands.protocol import build_protocol
from rheosim.errors import ConfigError, naming_the_config
from rheosim.io.config import load_config
from rheosim.io.outputs import OutputSet
from rheosim.io.results import (
    check_output_file,
)


# ---------------------------------------------------------------------------------- commands
@naming_the_config
def run_mesh(config: Path | str, output: Path | str, plot: Path | str | None = None,
             overrides: Sequence[str] = ()) -> Summary:
    """``rheosim mesh``: build the mesh of a config and write it as an HDF5 mesh (+ a PNG)."""
    loaded = load_config(config, overrides)
    check_output_file(output, "--output", input_files(loaded), kind="hdf5")
    if plot is not None:
        if Path(plot).resolve() == Path(output).resolve():
            raise ConfigError(f"--plot {plot}: the same file as --output; expected a PNG path "
                              "of its own, e.g. mesh.png")
        check_output_file(plot, "--plot", input_files(loaded), kind="png")
    from rheosim.commands.common import build_body
    from rheosim.fe.mesh_io import write_mesh_h5

    check_mesh_size(loaded, None, steps=False, solve=False)
    protocol = build_protocol(loaded)
    mesh = build_mesh(loaded, protocol)
    check_mesh_size(loaded, mesh, steps=False, solve=False)
    body = build_body(loaded, mesh, protocol)
    sets, _ = body.boundary_of(protocol)
    with OutputSet() as out:  # the PNG and the mesh file: both or neither
        if plot is not None:
            from rheosim.commands.plots import plot_mesh

            c, w = protocol.plate_center, protocol.plate_width
            plot_mesh(out.file(plot, "--plot"), mesh.nodes, mesh.triangles,
                      plate=(c - w / 2, c + w / 2),
                      axisymmetric=loaded.config.geometry.axisymmetric)
        tmp = out.file(output)
        write_mesh_h5(mesh, tmp)
        stamp_h5(tmp, loaded, input_files(loaded))
    outputs = [Path(output)] + ([Path(plot)] if plot is not None else [])
    rows = [("section", body.section_of.describe()),
            ("nodes", str(mesh.n_nodes)), ("triangles", str(mesh.n_elements)),
            ("area", fmt(mesh.area, "m²")), ("plate nodes", str(len(sets.plate))),
            ("floor nodes", str(len(sets.floor)))]
    return Summary("mesh", rows, outputs)
