"""Validated contact-law parameters (free Coulomb and Bonded Mohr-Coulomb) -> kernel constants.

Units: stiffnesses are contact stiffnesses in Pa/m (stress per metre of gap, per unit contact
length and unit depth), strengths in Pa, friction and damping ratio dimensionless, gaps in m.

The two-pass convention lives here and only here: each pass of the node-to-segment detection
applies ``pass_stiffness_factor`` times the stiffnesses and ``pass_strength_factor`` times the
bond strengths. The defaults (1 and 1/2) are the reference code's calibration: a face seen from
both sides is twice as stiff as one pass would make it, and its strength stays C_bond * L_c.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields


def _check_positive(name: str, value: float, allow_zero: bool = False, high: float | None = None,
                    high_open: bool = False, note: str = "") -> float:
    """value as a float, or ValueError naming the parameter and its whole allowed range."""
    left = "[0" if allow_zero else "(0"
    right = "inf)" if high is None else (f"{high:g})" if high_open else f"{high:g}]")
    rng = f"{left}, {right}{note}"
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number in {rng}, got {value!r}") from None
    too_high = high is not None and (v >= high if high_open else v > high)
    if not math.isfinite(v) or v < 0 or (v == 0 and not allow_zero) or too_high:
        raise ValueError(f"{name} must be in {rng}, got {value!r}")
    return v


@dataclass(frozen=True)
class ContactLaw:
    """Free (unbonded) contact law of MODEL.md, optionally with Bonded Mohr-Coulomb bonds.

    k_n: normal contact stiffness, Pa/m. k_t: tangential contact stiffness, Pa/m.
    mu_p: contact friction coefficient (-), in [0, 10]. gamma: normalised damping ratio (-), in [0, 1).
    k_bond: bond normal stiffness in tension, Pa/m (None: the law has no bonds).
    t_bond: bond tensile strength, Pa. c_bond: bond cohesion (shear strength at zero normal
    stress), Pa. gap_ini: initial gap below which two bonded subgrains are in contact, m.
    pass_stiffness_factor, pass_strength_factor: the two-pass convention (see module doc).
    """

    k_n: float = 5.6e15
    k_t: float = 5.6e15
    mu_p: float = 0.5
    gamma: float = 0.3
    k_bond: float | None = None
    t_bond: float | None = None
    c_bond: float | None = None
    gap_ini: float = 4e-10
    pass_stiffness_factor: float = 1.0
    pass_strength_factor: float = 0.5

    def __post_init__(self):
        _check_positive("k_n", self.k_n)
        _check_positive("k_t", self.k_t)
        _check_positive("mu_p", self.mu_p, allow_zero=True, high=10.0)
        _check_positive("gamma", self.gamma, allow_zero=True, high=1.0, high_open=True,
                        note=" (normalised damping ratio)")
        _check_positive("gap_ini", self.gap_ini, allow_zero=True)
        _check_positive("pass_stiffness_factor", self.pass_stiffness_factor)
        _check_positive("pass_strength_factor", self.pass_strength_factor)
        given = {n: getattr(self, n) for n in ("k_bond", "t_bond", "c_bond")}
        if any(v is not None for v in given.values()):
            missing = [n for n, v in given.items() if v is None]
            if missing:
                raise ValueError(
                    f"a bonded law needs k_bond, t_bond and c_bond together; missing {', '.join(missing)}"
                    " (give all three, or none for an unbonded law)"
                )
            _check_positive("k_bond", self.k_bond)
            _check_positive("t_bond", self.t_bond, allow_zero=True)
            _check_positive("c_bond", self.c_bond, allow_zero=True)

    @property
    def bonded(self) -> bool:
        return self.k_bond is not None

    @property
    def k_max(self) -> float:
        """Largest stiffness any contact can show (per pass), Pa/m."""
        ks = [self.k_n, self.k_t] + ([self.k_bond] if self.bonded else [])
        return max(ks) * self.pass_stiffness_factor

    @property
    def bond_opening(self) -> float:
        """Largest normal opening a bond survives in one pass, m (0 without bonds)."""
        if not self.bonded:
            return 0.0
        return self.t_bond * self.pass_strength_factor / (self.k_bond * self.pass_stiffness_factor)

    def kernel_constants(self) -> dict:
        """The per-pass constants the contact-law kernel reads."""
        w_k, w_s = self.pass_stiffness_factor, self.pass_strength_factor
        return dict(
            k_n=self.k_n * w_k,
            k_t=self.k_t * w_k,
            mu=self.mu_p,
            gamma=self.gamma,
            k_bond=(self.k_bond if self.bonded else self.k_n) * w_k,
            t_pass=(self.t_bond * w_s) if self.bonded else 0.0,
            c_pass=(self.c_bond * w_s) if self.bonded else 0.0,
        )

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> "ContactLaw":
        names = {f.name for f in fields(cls)}
        unknown = sorted(set(d) - names)
        if unknown:
            raise ValueError(f"unknown contact-law parameter(s) {unknown}; allowed: {sorted(names)}")
        return cls(**d)
