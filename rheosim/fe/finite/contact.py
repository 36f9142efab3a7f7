"""Unilateral contact with a rigid flat plate in the deformed configuration, and the floor.

The plate is the line y = H − d(t) (H the body's top in the reference configuration, d the
plate displacement of rheosim.fe.protocol, positive down). Every boundary node off the floor is
a candidate, so side surface that bulges and rolls onto the platen comes into contact; when the
plate is narrower than the body, only candidates whose *deformed* x lies within the plate take
part. A candidate in contact has its deformed y = Y + u_y held at the plate (a prescribed dof,
exact within the step) and carries the reaction λ = R (the residual of the discrete balance at
that dof; λ_y < 0 compresses). Conditions (Signorini, node-to-plate):

    gap g = (H − d) − (Y + u_y) ≥ 0,   λ_y ≤ 0,   g λ_y = 0,

enforced by an active set iterated with the Newton solve inside each step
(rheosim.fe.finite.stepper): a free candidate that penetrates (g < 0) enters, a contact node
whose reaction turns tensile (λ_y > 0) leaves.

Tangential conditions at a contact node: ``stick`` holds x at its value when the node touched;
``slip`` leaves it free (frictionless); Coulomb friction with coefficient μ sticks while
|λ_x| ≤ μ|λ_y| and otherwise slides with λ_x = μ|λ_y|·σ, σ = sign of the trial stick force
(return mapping): the node's x equation becomes R_x + μσ R_y = 0 (λ_y = R_y), a row
combination the Newton tangent includes exactly. A sliding node whose slip opposes σ·(−1)
(it moves the way friction pushes it) sticks again where it is. (Wriggers, Computational
Contact Mechanics, 2nd ed., §§5.2, 6.3: node-to-rigid-surface, active set, return mapping.)

The floor y = 0: ``fixed`` holds both dofs of its nodes, ``rollers`` u_y only (with one pinned
x for plane sections; an axisymmetric body's axis nodes have u_R = 0, so no pin) — the dofs of
rheosim.fe.body.Body.boundary.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from rheosim.fe.boundary import boundary_segments
from rheosim.fe.mesh import TriMesh

#: relative tolerance of the contact conditions: a reaction counts as tensile above this
#: fraction of the largest contact reaction, a gap as penetration below −this × the height
CONTACT_RTOL = 1e-9
#: the friction cone is left when |λ_x| exceeds μ|λ_y| by this relative margin (no chatter)
FRICTION_RTOL = 1e-9


@dataclass(frozen=True, eq=False)
class Candidates:
    """Plate contact candidates: every boundary node off the floor.

    nodes : node indices, (k,); X, Y : their reference coordinates, m; top : the reference top
    height H, m; segments : boundary edges between two candidates, as candidate indices (m, 2)
    (contact width); bilateral : (k,) True for the nodes held on the plate until the release
    (the paper's shorthand protocol: the plate nodes are attached, also in tension); window :
    (lo, hi) x range of the plate, m, or None when the plate covers the whole body.
    """

    nodes: np.ndarray
    X: np.ndarray
    Y: np.ndarray
    top: float
    segments: np.ndarray
    bilateral: np.ndarray
    window: tuple[float, float] | None

    @classmethod
    def build(cls, mesh: TriMesh, floor_nodes: np.ndarray, plate_nodes: np.ndarray,
              plate_width: float, plate_center: float, axisymmetric: bool,
              attached_plate: bool) -> Candidates:
        """The candidates of a body: boundary nodes minus the floor; ``plate_nodes`` (the top
        nodes under the plate) are bilateral when ``attached_plate``."""
        seg = boundary_segments(mesh)
        nodes = np.setdiff1d(np.unique(seg), floor_nodes)
        where = np.full(mesh.n_nodes, -1)
        where[nodes] = np.arange(nodes.size)
        s = where[seg]
        s = s[(s >= 0).all(axis=1)]
        x0, _, x1, y1 = mesh.bounding_box
        lo, hi = plate_center - plate_width / 2, plate_center + plate_width / 2
        tol = 1e-9 * (x1 - x0)
        window = None if (lo <= x0 + tol or axisymmetric) and hi >= x1 - tol else (lo, hi)
        bil = np.isin(nodes, plate_nodes) & bool(attached_plate)
        return cls(nodes, mesh.nodes[nodes, 0].copy(), mesh.nodes[nodes, 1].copy(), y1, s,
                   bil, window)

    @property
    def n(self) -> int:
        return int(self.nodes.size)

    @property
    def x_dofs(self) -> np.ndarray:
        return 2 * self.nodes

    @property
    def y_dofs(self) -> np.ndarray:
        return 2 * self.nodes + 1

    def under_plate(self, u: np.ndarray) -> np.ndarray:
        """(k,) True where the deformed x lies within the plate (all, for a full platen)."""
        if self.window is None:
            return np.ones(self.n, dtype=bool)
        x = self.X + u[self.x_dofs]
        tol = 1e-9 * (self.window[1] - self.window[0])
        return (x >= self.window[0] - tol) & (x <= self.window[1] + tol)

    def gap(self, u: np.ndarray, d: float) -> np.ndarray:
        """g = (H − d) − (Y + u_y) in m, (k,)."""
        return (self.top - d) - (self.Y + u[self.y_dofs])

    def width(self, active: np.ndarray, u: np.ndarray) -> float:
        """Deformed x-extent in m of the boundary edges whose two nodes are in contact."""
        both = active[self.segments].all(axis=1)
        x = self.X + u[self.x_dofs]
        return float(np.abs(x[self.segments[both, 0]] - x[self.segments[both, 1]]).sum())


@dataclass(frozen=True)
class ContactState:
    """The contact status of every candidate (k,): in contact, sliding (Coulomb), the x held by
    a sticking node (m, reference + u), and σ, the sign of a sliding node's friction force."""

    active: np.ndarray
    sliding: np.ndarray
    anchor: np.ndarray
    sign: np.ndarray

    @classmethod
    def initial(cls, cand: Candidates, plate_on_top: bool, n_dof: int) -> ContactState:
        """At t = 0: the plate just touches the top, so the top nodes under it are in contact
        (and the bilateral ones attached) when the first phase has the plate."""
        active = cand.bilateral | ((np.abs(cand.Y - cand.top) <= 1e-12 * max(cand.top, 1e-300))
                                   & cand.under_plate(np.zeros(n_dof))
                                   & plate_on_top)
        k = cand.n
        return cls(active, np.zeros(k, dtype=bool), cand.X.copy(), np.zeros(k))

    def released(self) -> ContactState:
        k = self.active.size
        return replace(self, active=np.zeros(k, dtype=bool), sliding=np.zeros(k, dtype=bool))


@dataclass(frozen=True)
class Tangential:
    """The tangential law: "stick", "slip" or "coulomb" with coefficient ``mu`` (-)."""

    kind: str
    mu: float = 0.0

    @classmethod
    def of(cls, contact: str, friction: float | None) -> Tangential:
        if friction is None:
            return cls(contact)
        return cls("coulomb", float(friction))


def prescribed_dofs(cand: Candidates, state: ContactState, tang: Tangential,
                    d: float) -> tuple[np.ndarray, np.ndarray]:
    """(dofs, values) the contact holds: the y of every contact node at the plate,
    u_y = H − d − Y; the x of a sticking node at its anchor, u_x = anchor − X."""
    a = state.active
    dofs = [cand.y_dofs[a]]
    vals = [cand.top - d - cand.Y[a]]
    if tang.kind != "slip":
        stick = a & ~state.sliding
        dofs.append(cand.x_dofs[stick])
        vals.append(state.anchor[stick] - cand.X[stick])
    return np.concatenate(dofs), np.concatenate(vals)


def friction_rows(cand: Candidates, state: ContactState,
                  tang: Tangential) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(x dofs, y dofs, μσ) of the sliding nodes: their x equation is R_x + μσ R_y = 0."""
    s = state.active & state.sliding
    return cand.x_dofs[s], cand.y_dofs[s], tang.mu * state.sign[s]


def update(cand: Candidates, state: ContactState, tang: Tangential, u: np.ndarray,
           R: np.ndarray, d: float, attached: bool, unilateral: bool
           ) -> tuple[ContactState, bool]:
    """The next active set after a converged Newton solve (module docstring), and whether it
    changed. u : displacement, R : balance residual (reactions at the held dofs), both (n_dof,)."""
    if not attached:
        return state, False
    lam_x, lam_y = R[cand.x_dofs], R[cand.y_dofs]
    active, sliding = state.active.copy(), state.sliding.copy()
    anchor, sign = state.anchor.copy(), state.sign.copy()
    x = cand.X + u[cand.x_dofs]
    scale = max(float(np.abs(lam_y[active]).max()) if active.any() else 0.0, 1e-300)
    inside = cand.under_plate(u)
    fixed = cand.bilateral if not unilateral else np.zeros(cand.n, dtype=bool)
    enter = ~active & inside & (cand.gap(u, d) < -CONTACT_RTOL * cand.top)
    leave = active & ~fixed & ((lam_y > CONTACT_RTOL * scale) | ~inside)
    active[enter] = True
    anchor[enter] = x[enter]
    sliding[enter] = False
    active[leave] = False
    sliding[leave] = False
    if tang.kind == "coulomb":
        cone = tang.mu * np.abs(lam_y)
        on = active & ~enter
        slip_now = on & ~sliding & (np.abs(lam_x) > cone * (1 + FRICTION_RTOL) + 1e-300)
        sign[slip_now] = np.sign(lam_x[slip_now])
        # a sliding node moving along its friction force (λ_x σ > 0 pushes it back) re-sticks
        back = on & sliding & ((x - anchor) * sign > CONTACT_RTOL * cand.top)
        sliding[slip_now] = True
        sliding[back] = False
        anchor[back] = x[back]
    changed = bool(np.any(active != state.active) or np.any(sliding != state.sliding))
    return ContactState(active, sliding, anchor, sign), changed


def settle_anchors(cand: Candidates, state: ContactState, u: np.ndarray) -> ContactState:
    """After an accepted step: a sliding node's anchor (the x it sticks at, and the start of
    its slip in the next step) moves to where it is."""
    s = state.active & state.sliding
    if not s.any():
        return state
    anchor = state.anchor.copy()
    anchor[s] = cand.X[s] + u[cand.x_dofs[s]]
    return replace(state, anchor=anchor)
