"""Which degrees of freedom the floor and the plate constrain (shared by solver and quasistatic).

Dofs are interleaved per node: 2·node (x) and 2·node + 1 (y).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rheosim.errors import ProtocolError
from rheosim.fe.mesh import NodeSets, TriMesh

CONTACTS = ("stick", "slip")
FLOORS = ("fixed", "rollers")


def check_contact_floor(contact: str, floor: str) -> None:
    """Raise ProtocolError unless contact is "stick"/"slip" and floor "fixed"/"rollers"."""
    if contact not in CONTACTS:
        raise ProtocolError(f"plate contact must be one of {CONTACTS}, got {contact!r}")
    if floor not in FLOORS:
        raise ProtocolError(f"floor must be one of {FLOORS}, got {floor!r}")


@dataclass(frozen=True, eq=False)
class BoundaryDofs:
    """Constrained dofs (sorted int arrays).

    floor : dofs held at zero in every phase (all floor dofs for a fixed floor; for rollers the
        y dofs plus one pinned x dof, which removes the rigid x translation; axisymmetric: also
        the radial dofs of the nodes on the axis, and no pin).
    plate_y : y dofs of the plate nodes (prescribed u_y while the plate is attached).
    plate_x : x dofs of the plate nodes held at their current value while attached ("stick");
        empty for "slip".
    """

    floor: np.ndarray
    plate_y: np.ndarray
    plate_x: np.ndarray

    def constrained(self, plate_attached: bool) -> np.ndarray:
        """Sorted constrained dofs with the plate attached or not."""
        if not plate_attached:
            return self.floor
        return np.union1d(self.floor, np.union1d(self.plate_y, self.plate_x))


def boundary_dofs(
    mesh: TriMesh, sets: NodeSets, contact: str, floor: str, plate_center: float,
    axis: np.ndarray | None = None,
) -> BoundaryDofs:
    """Constrained dofs for a floor condition and a plate contact.

    For a roller floor the pinned x dof is the floor node nearest the plate centre, so a
    symmetric problem stays symmetric. ``axis``: the nodes on the symmetry axis of an
    axisymmetric body; their radial (x) dofs are held at 0 in every phase, which also removes
    the rigid x translation (no pin).
    """
    check_contact_floor(contact, floor)
    fl = sets.floor
    if fl.size == 0:
        raise ProtocolError("the mesh has no floor nodes (y = y_min); expected a flat bottom")
    if floor == "fixed":
        floor_dofs = np.sort(np.concatenate([2 * fl, 2 * fl + 1]))
    elif axis is not None and axis.size:
        floor_dofs = np.sort(2 * fl + 1)
    else:
        pin = fl[np.argmin(np.abs(mesh.nodes[fl, 0] - plate_center))]
        floor_dofs = np.sort(np.concatenate([2 * fl + 1, [2 * pin]]))
    if axis is not None and axis.size:
        floor_dofs = np.union1d(floor_dofs, 2 * np.asarray(axis, dtype=np.int64))
    plate = np.setdiff1d(sets.plate, fl)
    plate_x = 2 * plate if contact == "stick" else np.zeros(0, dtype=np.int64)
    return BoundaryDofs(floor=floor_dofs, plate_y=2 * plate + 1, plate_x=np.sort(plate_x))
