"""Per-body and per-pair fields derived from the contact slots, for output and analysis.

Everything here reads host copies of the State (no kernel) after a step; units are SI per metre
of depth (forces N/m, stresses Pa). Contacts are two-pass: a node of A touching a segment of B
fills one of A's node slots, and B's nodes touching A fill B's slots, so every sum below runs
over both passes. A slot's force on A is ``fn n - ft t`` with n its contact normal (pointing
from B toward A), t = (-n_y, n_x) and fn compression positive; B receives the opposite force at
the projection point ``candidate_arm_b`` (relative to B's centroid).

Equivalent stress of a subgrain (the Love-Weber average): sigma_ij = (1/A) sum_c f_i x_j over
every contact force f acting on the body at its arm x from the centroid (both passes), with A
the body area; the tensor is symmetrised. Tension is positive in the tensor, as usual in
continuum mechanics; the scalar summaries use the granular sign:
- ``stress_mean`` p = -(sigma_xx + sigma_yy) / 2, compression positive (Pa);
- ``stress_shear`` q = sqrt(((sigma_xx - sigma_yy) / 2)^2 + sigma_xy^2), the largest in-plane
  shear stress (Pa).
The forces are those of the last step (slot_fn/slot_ft and the narrowphase's normals); right
after a checkpoint is restored the normals are not set until the next step.
"""

from __future__ import annotations

import numpy as np


def _host(arr) -> np.ndarray:
    # .numpy() of a CPU Warp array is a view of live memory: copy before keeping it
    return np.array(arr.numpy(), copy=True)


def wrap_dx(model, dx: np.ndarray) -> np.ndarray:
    """Minimum-image x component of displacement vectors (n, 2) in periodic models (m)."""
    if model.periodic:
        dx = dx.copy()
        dx[:, 0] -= model.period * np.round(dx[:, 0] / model.period)
    return dx


def slot_table(model, state) -> dict[str, np.ndarray]:
    """The occupied contact slots of the last step as flat host arrays.

    Returns node, body_a (the node's body), body_b (partner), bond (bond id or -1), fn, ft (N/m),
    force (on body_a, N/m, (k, 2)), arm_a and arm_b (m, force points relative to each centroid)
    and point (the node's world position, m). ``active`` marks slots carrying force (bonds that
    are intact always count).
    """
    partner = _host(state.contacts.slot_partner)
    sel = np.flatnonzero(partner >= 0)
    node = sel // model.slots
    fn = _host(state.contacts.slot_fn)[sel].astype(np.float64)
    ft = _host(state.contacts.slot_ft)[sel].astype(np.float64)
    n = _host(state.contacts.candidate_normal)[sel].astype(np.float64).reshape(-1, 2)
    arm_b = _host(state.contacts.candidate_arm_b)[sel].astype(np.float64).reshape(-1, 2)
    offset = _host(state.node_offset).astype(np.float64).reshape(-1, 2)
    q = _host(state.body_q).astype(np.float64).reshape(-1, 3)
    bond = _host(state.contacts.slot_bond)[sel]
    body_a = model.node_body_np[node]
    tang = np.stack([-n[:, 1], n[:, 0]], axis=1)
    force = fn[:, None] * n - ft[:, None] * tang
    arm_a = offset[node]
    return dict(
        node=node, body_a=body_a, body_b=partner[sel], bond=bond, fn=fn, ft=ft, force=force,
        arm_a=arm_a, arm_b=arm_b, point=q[body_a, :2] + arm_a,
        active=(bond >= 0) | (fn != 0.0) | (ft != 0.0),
    )


def subgrain_stress(model, state, slots: dict | None = None) -> dict[str, np.ndarray]:
    """Love-Weber average stress of every body (see module docstring).

    Returns ``tensor`` (n_bodies, 2, 2) symmetric, tension positive, Pa; ``mean`` p and
    ``shear`` q (n_bodies,), Pa. Walls get values too (their area is their polygon's).
    """
    s = slots if slots is not None else slot_table(model, state)
    nb = model.n_bodies
    moment = np.zeros((nb, 2, 2))
    f = s["force"]
    # the force on A at its node, and the reaction on B at the projection point
    np.add.at(moment, s["body_a"], f[:, :, None] * s["arm_a"][:, None, :])
    np.add.at(moment, s["body_b"], -f[:, :, None] * s["arm_b"][:, None, :])
    sigma = moment / model.body_area_np[:, None, None]
    sigma = 0.5 * (sigma + np.transpose(sigma, (0, 2, 1)))
    sxx, syy, sxy = sigma[:, 0, 0], sigma[:, 1, 1], sigma[:, 0, 1]
    return dict(tensor=sigma, mean=0.0 - 0.5 * (sxx + syy), shear=np.hypot(0.5 * (sxx - syy), sxy))


def contact_counts(model, slots: dict) -> dict[str, np.ndarray]:
    """Per body, the contact slots (both passes) that are intact bonds and active free contacts.

    ``bonded_fraction`` = bonded / (bonded + free), NaN for a body touching nothing.
    """
    nb = model.n_bodies
    is_bond = slots["bond"] >= 0
    is_free = slots["active"] & ~is_bond
    bonded = np.zeros(nb)
    free = np.zeros(nb)
    for body in (slots["body_a"], slots["body_b"]):
        bonded += np.bincount(body[is_bond], minlength=nb)
        free += np.bincount(body[is_free], minlength=nb)
    total = bonded + free
    with np.errstate(invalid="ignore", divide="ignore"):
        frac = np.where(total > 0, bonded / np.where(total > 0, total, 1.0), np.nan)
    return dict(bonded=bonded.astype(np.int64), free=free.astype(np.int64), bonded_fraction=frac)


def _sum_by(inv: np.ndarray, values: np.ndarray, k: int) -> np.ndarray:
    """Sums of ``values`` (n,) or (n, 2) per group ``inv`` (float64, k rows)."""
    values = np.asarray(values, dtype=np.float64)
    if values.ndim == 1:
        return np.bincount(inv, values, k).astype(np.float64)
    return np.stack([np.bincount(inv, values[:, j], k) for j in range(values.shape[1])], 1).astype(np.float64)


def pair_forces(model, state, which: str, slots: dict | None = None) -> dict[str, np.ndarray]:
    """Contact forces summed per pair of bodies, for force-chain pictures.

    which: "bond" (intact bonds) or "free" (active contacts that are not bonds).
    Returns, per pair (body_a < body_b): count (slots, both passes), force (net force on body_a
    from body_b, N/m, (k, 2)), normal_force (sum of the slots' fn, N/m, compression positive),
    and the line to draw: start (m) at a free body's centroid and end (m) at the partner's
    centroid (nearest periodic image), or at the mean contact point if the partner is a wall.
    """
    if which not in ("bond", "free"):
        raise ValueError(f"which must be 'bond' or 'free', got {which!r}")
    s = slots if slots is not None else slot_table(model, state)
    sel = (s["bond"] >= 0) if which == "bond" else (s["active"] & (s["bond"] < 0))
    a, b = s["body_a"][sel].astype(np.int64), s["body_b"][sel].astype(np.int64)
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    keys, inv = np.unique(lo * model.n_bodies + hi, return_inverse=True)
    k = len(keys)
    sign = np.where(a == lo, 1.0, -1.0)  # force on the lower-index body
    f = s["force"][sel] * sign[:, None]
    force = _sum_by(inv, f, k).reshape(k, 2)
    body_a, body_b = keys // model.n_bodies, keys % model.n_bodies
    start, end = _pair_lines(model, state, body_a, body_b, inv, s["point"][sel])
    return dict(body_a=body_a, body_b=body_b, count=np.bincount(inv, minlength=k).astype(np.int64),
                force=force, normal_force=_sum_by(inv, s["fn"][sel], k), start=start, end=end)


def _pair_lines(model, state, body_a, body_b, inv, points):
    q = _host(state.body_q).astype(np.float64).reshape(-1, 3)[:, :2]
    kin = model.body_kinematic_np
    # draw from the free body: swap where body_a is a wall
    first = np.where(kin[body_a] == 1, body_b, body_a)
    other = np.where(kin[body_a] == 1, body_a, body_b)
    start = q[first]
    k = len(body_a)
    rel_pts = wrap_dx(model, points - start[inv]).reshape(-1, 2)
    mean_pt = _sum_by(inv, rel_pts, k).reshape(k, 2) / np.maximum(np.bincount(inv, minlength=k), 1)[:, None]
    to_centroid = wrap_dx(model, q[other] - start)
    end = start + np.where((kin[other] == 1)[:, None], mean_pt, to_centroid)
    return start, end
