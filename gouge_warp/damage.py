"""Damage: the fraction of a subgrain's initial bonds that are broken.

A bond is one intact node contact created at the start (see Model._make_bonds); each bond
counts for both subgrains it joins. Definitions used everywhere in gouge-warp:
- subgrain damage D_i = broken bonds of i / initial bonds of i, in [0, 1] (1: detached);
  subgrains that started with no bond have no damage value (NaN) and are left out of means;
- grain damage = unweighted mean of the damage of its subgrains;
- sample damage = unweighted mean over all subgrains that started with bonds.
Relative damage counts only bonds broken since a reference (``reset``), over the bonds that were
intact at that moment: the shear scene resets it at the start of shearing.
"""

from __future__ import annotations

import numpy as np


class DamageCounter:
    def __init__(self, model):
        self.model = model
        self.initial = model.body_initial_bonds_np.astype(np.float64)
        self._reference = np.ones(model.n_bonds, dtype=bool)

    def _counts(self, intact: np.ndarray) -> np.ndarray:
        m = self.model
        broken = ~intact[: m.n_bonds]
        return (np.bincount(m.bond_body_a_np[broken], minlength=m.n_bodies)
                + np.bincount(m.bond_body_b_np[broken], minlength=m.n_bodies)).astype(np.float64)

    def intact(self, state) -> np.ndarray:
        return state.bond_intact.numpy()[: self.model.n_bonds].astype(bool)

    def reset(self, state) -> None:
        """Take the current bond state as the reference of relative damage."""
        self._reference = self.intact(state).copy()

    def subgrain(self, state, relative: bool = False) -> np.ndarray:
        """Damage of every body (NaN for bodies without initial bonds, walls included)."""
        m = self.model
        intact = self.intact(state)
        if relative:
            ref = self._reference
            denom = (np.bincount(m.bond_body_a_np[ref], minlength=m.n_bodies)
                     + np.bincount(m.bond_body_b_np[ref], minlength=m.n_bodies)).astype(np.float64)
            broken = ref & ~intact
            num = (np.bincount(m.bond_body_a_np[broken], minlength=m.n_bodies)
                   + np.bincount(m.bond_body_b_np[broken], minlength=m.n_bodies)).astype(np.float64)
        else:
            denom, num = self.initial, self._counts(intact)
        with np.errstate(invalid="ignore", divide="ignore"):
            d = np.where(denom > 0, num / np.where(denom > 0, denom, 1.0), np.nan)
        return d

    def grain(self, state, relative: bool = False) -> dict[int, float]:
        d = self.subgrain(state, relative)
        g = self.model.body_grain_np
        out = {}
        for gid in np.unique(g[g >= 0]):
            vals = d[(g == gid) & ~np.isnan(d)]
            out[int(gid)] = float(vals.mean()) if len(vals) else float("nan")
        return out

    def sample(self, state, relative: bool = False) -> float:
        d = self.subgrain(state, relative)
        d = d[~np.isnan(d)]
        return float(d.mean()) if len(d) else 0.0

    def broken_fraction(self, state) -> float:
        """Fraction of all bonds that are broken (bond-weighted, for reference)."""
        n = self.model.n_bonds
        return float((~self.intact(state)).sum() / n) if n else 0.0
