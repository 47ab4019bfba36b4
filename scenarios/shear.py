"""Direct shear of a fault gouge between toothed blocks, periodic along x, under a constant
normal stress (SCENARIOS.md C).

Phases: ``approach`` (the top block moves down at ``approach_velocity`` until the gouge
resists with 1 % of the target stress: a loose packing is not left to fall under the servo),
``ramp`` (the target normal stress grows linearly to ``normal_stress`` over
``ramp_time``), ``hold`` (until compaction is steady: the layer thickness changes by less than
``hold_tolerance`` of itself over ``hold_window``, after at least one window and at most
``max_hold_time``), ``shear`` (the top block moves at ``shear_velocity`` to
``shear_displacement`` while the servo keeps the normal stress). The hold also requires the
measured normal stress to be within ``servo_tolerance`` of the target at the end of the window.

Servo: the top block's vertical motion is force-driven, M dv/dt = F_gouge - sigma_N L - c (v - v_ref),
v_ref the block's own velocity averaged (exponentially) over ``servo_follow`` servo periods.
Its mass and damping come from the stiffness of its face, K = 2 k_n L (both passes over the
whole face, the stiffest the gouge can be): the block's period against K is ``servo_period``
critical time steps (the model's dt_crit, whatever dt_safety is), and c is ``servo_damping``
times the critical damping against K. Against the softer real gouge the block is then
over-damped: it tracks without ringing. The damper acts on the departure from the slow mean
velocity, not on the velocity itself: a plain damper resists a block that must keep rising on a
dilating gouge and biases sigma_N by c v / L (small preset: RMS error 8.2 % with it, 4.8 % then).
The block's period was 100 dt_crit until the stresses became record means: at 100 a layer that
collapses suddenly leaves the heavy block behind (small preset, seed 1: 7.5 % RMS, the stress
28 MPa short, then 31 MPa over), at 25 it follows (0.6 %). The tracking error is recorded and
summarised (RMS and max over the shear phase).

Friction mu = tau / sigma_N with tau the shear reaction on the top block over L and sigma_N the
measured normal stress, both means over the record's steps (one step's reaction rings with the
contacts' vibration); compaction is the loss of layer thickness since the start of shear over
that thickness; the inertial number I = gamma_dot d50 sqrt(rho / sigma_N), gamma_dot = V3 / h, for
the mean free thickness h and for the gap between the tooth tips (where shear localises).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from gouge_warp.config import Param

from .base import Observable, Phase, Scene
from .building import add_sample_bodies, number_list
from .run_folder import SeriesWriter


class ShearScene(Scene):
    name = "shear"
    # the series column and the parameter it runs to (`gouge-warp status`: how far a run got)
    progress_column = ("shear_displacement", "shear_displacement")
    scene_params = [
        Param("n_grains", 70, "-", 1, 100000, "number of grains", kind=int, low_open=False),
        Param("d50", 285e-6, "m", 0, None, "median (area-weighted) grain diameter"),
        Param("subgrain_size", 28.5e-6, "m", 0, None, "mean subgrain diameter"),
        Param("layer_thickness", 3e-3, "m", 0, None, "mean free thickness of the layer"),
        Param("period_length", 2e-3, "m", 0, None, "length of the periodic domain along x"),
        Param("tooth_height", 1e-3, "m", 0, None, "tooth height", low_open=False),
        Param("tooth_spacing", 2e-3, "m", 0, None, "tooth spacing"),
        Param("tooth_base_width", 1e-3, "m", 0, None, "tooth width at its base"),
        Param("tooth_tip_width", 0.2e-3, "m", 0, None, "tooth width at its tip", low_open=False),
        Param("block_thickness", 0.5e-3, "m", 0, None, "slab thickness of each block"),
        Param("normal_stress", 40e6, "Pa", 0, None, "target normal stress sigma_N"),
        Param("shear_velocity", 1.0, "m/s", 0, 100, "shear velocity of the top block (V3)"),
        Param("shear_displacement", 2.5e-3, "m", 0, None, "shear displacement to reach"),
        Param("approach_velocity", 0.5, "m/s", 0, 100, "top block velocity until it touches the gouge"),
        Param("ramp_time", 5e-5, "s", 0, None, "duration of the normal-stress ramp"),
        Param("hold_window", 1e-5, "s", 0, None, "window of the steady-compaction test"),
        Param("hold_tolerance", 1e-4, "-", 0, 1, "relative thickness change allowed over one window"),
        Param("max_hold_time", 2e-4, "s", 0, None, "longest hold"),
        Param("servo_period", 25.0, "dt_crit", 10, None, "servo block period against its face stiffness, in "
              "critical time steps (not in steps: the servo must not change with dt_safety); a lighter block "
              "follows a collapsing layer sooner (small preset, 4 seeds: RMS error <= 0.6 % at 25, up to 7.5 % "
              "at 100)"),
        Param("servo_damping", 0.2, "-", 0, 10, "servo damping, fraction of critical against the face stiffness",
              low_open=False),
        Param("servo_follow", 20.0, "servo periods", 0, None, "the damper acts on the block's velocity relative "
              "to its mean over this many servo periods, so a block riding a dilating gouge is not resisted "
              "(0: relative to rest, which biases sigma_N by c v / L)", low_open=False),
        Param("servo_tolerance", 0.05, "-", 0, 1, "hold ends only with the stress within this fraction of the target"),
        Param("record_displacement", 2.5e-6, "m", 0, None, "shear displacement between records"),
        Param("map_displacements", "0,0.5e-3,1.5e-3,2.5e-3", kind=str, doc="displacements of the maps (m)"),
    ]
    common_overrides = dict(k_n=1.3e15, k_t=1.3e15, k_bond=1.3e15, t_bond=300e6, c_bond=300e6, gap_ini=6e-9)
    presets = {
        "reference": dict(),
        "small": dict(n_grains=6, d50=180e-6, subgrain_size=60e-6, layer_thickness=0.3e-3, period_length=1.0e-3,
                      tooth_height=0.1e-3, tooth_spacing=1.0e-3, tooth_base_width=0.4e-3, tooth_tip_width=0.1e-3,
                      block_thickness=0.2e-3, shear_displacement=0.1e-3, shear_velocity=0.2, ramp_time=2e-5,
                      hold_window=5e-6, max_hold_time=1e-4, record_displacement=0.5e-6,
                      map_displacements="0,0.05e-3,0.1e-3"),
    }
    default_preset = "reference"
    persist = ("phase", "t", "t_phase", "disp", "h_shear", "hold_ref", "sigma", "target", "errors",
               "max_inertial", "max_inertial_tip", "map_disps", "damage_reference")
    observables = (
        Observable("time", "s", lambda s: s.t),
        Observable("phase", "-", lambda s: s.phase_index()),
        Observable("shear_displacement", "m", lambda s: s.disp),
        Observable("friction", "-", lambda s: s.tau / s.sigma if s.sigma > 0 else float("nan")),
        Observable("shear_stress", "Pa", lambda s: s.tau),
        Observable("normal_stress", "Pa", lambda s: s.sigma),
        Observable("target_stress", "Pa", lambda s: s.target),
        Observable("servo_error", "Pa", lambda s: s.sigma - s.target),
        Observable("layer_thickness", "m", lambda s: s.h),
        Observable("compaction", "-", lambda s: (s.h_shear - s.h) / s.h_shear if s.h_shear else 0.0),
        Observable("damage", "-", lambda s: s.damage.sample(s.state)),
        Observable("damage_relative", "-", lambda s: s.damage.sample(s.state, relative=True) if s.h_shear else 0.0),
        Observable("inertial_number", "-", lambda s: s.inertial),
        Observable("inertial_number_tip_gap", "-", lambda s: s.inertial_tip),
        Observable("broken_bonds", "-", lambda s: s.broken_bonds()),
    )
    phases = (
        Phase("approach", "the top block moves down at approach_velocity",
              ends=lambda s: s.sigma >= 0.01 * s.config["normal_stress"]),
        Phase("ramp", "the servo drives the top block; its target grows linearly to normal_stress over ramp_time",
              enter=lambda s: s._servo_on(), before_chunk=lambda s: s._ramp_target(),
              ends=lambda s: s.t_phase >= s.config["ramp_time"]),
        Phase("hold", "the servo holds normal_stress until the compaction is steady",
              enter=lambda s: s._hold(), ends=lambda s: s._compaction_steady()),
        Phase("shear", "the top block moves along x at shear_velocity; the servo holds normal_stress",
              enter=lambda s: s._shear()),
    )
    PHASES = tuple(p.name for p in phases)  # the series' phase column is an index into this

    @property
    def damage_reference(self):
        return self.damage._reference.astype(int).tolist()

    @damage_reference.setter
    def damage_reference(self, value):
        self.damage._reference = np.asarray(value, dtype=bool)

    # -- build --------------------------------------------------------------------------------
    def make_sample(self):
        """The gouge sample (a geometry Sample with walls "bottom_block" and "top_block")."""
        from gouge_warp.geometry.presets import shear_sample

        c = self.config
        return shear_sample(
            n_grains=c["n_grains"], d50=c["d50"], subgrain_size=c["subgrain_size"],
            layer_thickness=c["layer_thickness"], period_length=c["period_length"], tooth_height=c["tooth_height"],
            tooth_spacing=c["tooth_spacing"], seed=c["seed"], tooth_base_width=c["tooth_base_width"],
            tooth_tip_width=c["tooth_tip_width"], block_thickness=c["block_thickness"],
            lattice_noise=c["lattice_noise"], gap_ini=c["gap_ini"])

    def make_builder(self):
        from gouge_warp.model import ModelBuilder

        return ModelBuilder(periodic_x=(0.0, self.config["period_length"]))

    def build(self, b, s) -> None:
        c = self.config
        L = c["period_length"]
        add_sample_bodies(b, s, c["density"])
        self.bottom = b.add_wall(s.walls["bottom_block"], name="bottom block", periodic_span=True)
        self.top = b.add_wall(s.walls["top_block"], motion="servo", name="top block", periodic_span=True)
        y0, y1 = s.domain["y0"], s.domain["y1"]
        t = c["block_thickness"]
        b.set_domain(0.0, y0 - t, L, y1 + t)

    def start(self) -> None:
        c, s = self.config, self.sample
        L = c["period_length"]
        self.L = L
        k_face = 2.0 * self.law.k_n * L
        # in critical steps, not steps: tied to dt, the block's mass went as dt^2, so that
        # dt_safety 0.7 made it 7.8x heavier than 0.25 and the servo error 14 % instead of 2 %
        # on the small preset (docs/speed_vs_error.md)
        tau = c["servo_period"] * self.model.dt_critical / (2 * math.pi)
        self.servo_mass = k_face * tau * tau
        self.servo_c = c["servo_damping"] * 2.0 * math.sqrt(self.servo_mass * k_face)
        self.servo_follow_s = c["servo_follow"] * 2 * math.pi * tau
        self.control.set_wall_velocity(self.top, 0.0, -c["approach_velocity"], 0.0)
        self.base_gap = float(self.model.q0_np[self.top, 1] - self.model.q0_np[self.bottom, 1])
        self.h_initial = s.info.get("layer", {}).get("layer_thickness", c["layer_thickness"])
        self.phase = "approach"
        self.t = 0.0
        self.t_phase = 0.0
        self.disp = 0.0
        self.h_shear = None
        self.hold_ref = None
        self.sigma = 0.0
        self.target = 0.0
        self.errors: list[float] = []
        self.max_inertial = 0.0
        self.max_inertial_tip = 0.0
        # The gap between the tooth tips (where the shear localises, so its strain rate is the
        # higher one) is the mean free thickness less a constant set by the teeth (docs/geometry.md);
        # a sample without teeth has none.
        layer = s.info.get("layer", {})
        self.tip_gap_offset = (float(layer["layer_thickness"] - layer["tip_to_tip"])
                               if "tip_to_tip" in layer else 0.0)
        self.map_disps = number_list(c["map_displacements"], "map_displacements")

    def record_travel(self) -> tuple[float, float]:
        return self.config["record_displacement"], self.config["shear_velocity"]

    # -- helpers ------------------------------------------------------------------------------
    def thickness(self) -> float:
        """Current mean layer thickness: the initial one plus the top block's vertical motion."""
        q = self.state.body_q.numpy()
        gap = float(q[self.top, 1] - q[self.bottom, 1])
        return self.h_initial + (gap - self.base_gap)

    def _set_target(self, sigma: float) -> None:
        self.target = sigma
        self.control.wall_force_np[self.top, 1] = -sigma * self.L
        self.control.push()

    # -- loop -----------------------------------------------------------------------------------
    def _ramp_target(self) -> None:
        c = self.config
        self._set_target(c["normal_stress"] * min(1.0, (self.t_phase + self.steps_per_record * self.sim.dt)
                                                   / c["ramp_time"]))

    def measure(self) -> None:
        c = self.config
        dt_chunk = self.steps_per_record * self.sim.dt
        self.t += dt_chunk
        self.t_phase += dt_chunk
        if self.phase == "shear":
            self.disp += c["shear_velocity"] * dt_chunk
        f = self.state.mean_force()
        self.state.reset_mean_force()
        self.sigma = float(f[self.top, 1]) / self.L
        self.tau = -float(f[self.top, 0]) / self.L
        self.h = h = self.thickness()
        self.inertial = self.inertial_tip = float("nan")
        if self.phase == "shear":
            self.errors.append(self.sigma - self.target)
            if self.sigma > 0:
                self.inertial = inertial = self._inertial_number(h)
                if inertial > 1e-3 and self.max_inertial <= 1e-3:
                    self.log.warning("inertial number %.2e exceeds 1e-3 at %.3g m of shear: not quasi-static",
                                     inertial, self.disp)
                self.max_inertial = max(self.max_inertial, inertial)
                h_tip = h - self.tip_gap_offset
                if h_tip > 0:
                    self.inertial_tip = self._inertial_number(h_tip)
                    if self.inertial_tip > 1e-3 and self.max_inertial_tip <= 1e-3 and inertial <= 1e-3:
                        # (shear localises between the tips: the mean thickness can hide it)
                        self.log.warning("inertial number over the tooth-tip gap %.2e exceeds 1e-3 at %.3g m of "
                                         "shear: not quasi-static where shear localises", self.inertial_tip,
                                         self.disp)
                    self.max_inertial_tip = max(self.max_inertial_tip, self.inertial_tip)

    def after_record(self) -> None:
        # the maps are drawn at the record that reaches their displacement (the first one at
        # the start of shear, right after the damage reference is reset)
        while self.phase == "shear" and self.map_disps and self.disp >= self.map_disps[0] - 1e-12:
            self._maps(self.map_disps.pop(0))

    def _inertial_number(self, thickness: float) -> float:
        """I = (V3 / thickness) d50 sqrt(rho / sigma_N) at the measured normal stress."""
        c = self.config
        return (c["shear_velocity"] / thickness) * c["d50"] * math.sqrt(c["density"] / self.sigma)

    def _servo_on(self) -> None:
        """From here the block is force-driven: the servo takes over at the stress reached."""
        c = self.config
        self.t_phase = self.sigma / c["normal_stress"] * c["ramp_time"]
        self.control.set_wall_velocity(self.top, 0.0, 0.0, 0.0)
        self.state_qd_zero_top()
        self.control.set_servo(self.top, force_y=-self.sigma * self.L, mass=self.servo_mass, damping=self.servo_c,
                               follow_time=self.servo_follow_s)
        self.target = self.sigma
        self.log.info("top block touched the gouge at t = %.3g s; servo on", self.t)

    def _hold(self) -> None:
        self._set_target(self.config["normal_stress"])
        self.t_phase, self.hold_ref = 0.0, [0.0, self.h]
        self.log.info("normal stress reached %.3g Pa at t = %.3g s; holding", self.sigma, self.t)

    def _compaction_steady(self) -> bool:
        """The hold's end, checked once per hold_window: the thickness changed by less than
        hold_tolerance of itself over the window and the stress is within servo_tolerance of the
        target (or max_hold_time is over). Otherwise the next window starts here."""
        c, h = self.config, self.h
        t_ref, h_ref = self.hold_ref
        if self.t_phase - t_ref < c["hold_window"]:
            return False
        steady = (abs(h - h_ref) <= c["hold_tolerance"] * h
                  and abs(self.sigma - self.target) <= c["servo_tolerance"] * self.target)
        if steady or self.t_phase >= c["max_hold_time"]:
            if not steady:
                self.log.warning("compaction not steady after max_hold_time = %.3g s; shearing anyway",
                                 c["max_hold_time"])
            return True
        self.hold_ref = [self.t_phase, h]
        return False

    def _shear(self) -> None:
        c = self.config
        self.t_phase = 0.0
        self.h_shear = self.h
        self.damage.reset(self.state)
        self.control.set_wall_velocity(self.top, c["shear_velocity"], 0.0, 0.0)
        self.log.info("compaction steady (h = %.6g m); shearing at %.3g m/s", self.h, c["shear_velocity"])

    def state_qd_zero_top(self) -> None:
        """Stop the top block before the servo takes it over (no carried-over approach speed)."""
        qd = self.state.body_qd.numpy().copy()
        qd[self.top] = 0.0
        self.state.body_qd.assign(qd)

    def done(self) -> bool:
        if self.phase == "approach" and self.thickness() < 0.3 * self.h_initial:
            raise RuntimeError("the top block came down to 30 % of the layer thickness without meeting the gouge")
        return self.phase == "shear" and self.disp >= self.config["shear_displacement"] - 1e-15

    def progress_fraction(self) -> float:
        return min(1.0, self.disp / self.config["shear_displacement"])

    def progress_text(self) -> str:
        return f"{self.phase} disp {self.disp * 1e3:.3f} mm sigma_N {self.sigma / 1e6:.1f} MPa"

    def _force_chains(self):
        """Centroid-to-centroid segments of every loaded contact pair with their normal force (N/m)."""
        m = self.model
        part = self.state.contacts.slot_partner.numpy()
        fn = self.state.contacts.slot_fn.numpy()
        a = np.repeat(m.node_body_np, m.slots)
        sel = (part >= 0) & (fn > 0)
        pa, pb, f = a[sel], part[sel], fn[sel]
        key = np.minimum(pa, pb).astype(np.int64) * m.n_bodies + np.maximum(pa, pb)
        uk, inv = np.unique(key, return_inverse=True)
        force = np.bincount(inv, weights=f)
        i, j = uk // m.n_bodies, uk % m.n_bodies
        q = self.state.body_q.numpy()
        keep = (m.body_kinematic_np[i] == 0) & (m.body_kinematic_np[j] == 0)
        p0, p1 = q[i[keep], :2], q[j[keep], :2].copy()
        p1[:, 0] -= self.L * np.round((p1[:, 0] - p0[:, 0]) / self.L)
        return np.stack([p0, p1], axis=1), force[keep]

    # -- products -------------------------------------------------------------------------------
    def summary(self, series: SeriesWriter) -> dict:
        phase = series.array("phase")
        sh = phase == self.PHASES.index("shear")
        disp, mu = series.array("shear_displacement")[sh], series.array("friction")[sh]
        comp, dmg = series.array("compaction")[sh], series.array("damage")
        err = np.array(self.errors)
        out = dict(n_grains=self.sample.n_grains, n_subgrains=self.model.n_dynamic, n_bonds=self.model.n_bonds,
                   dt_s=self.sim.dt, servo_mass_kg_per_m=self.servo_mass, servo_damping_ns_per_m2=self.servo_c,
                   servo_follow_time_s=self.servo_follow_s,
                   initial_layer_thickness_m=self.h_initial, shear_start_thickness_m=self.h_shear,
                   solid_fraction=self.sample.solid_fraction)
        if len(mu):
            k = int(np.nanargmax(mu))
            last = disp >= 0.6 * disp[-1]
            out |= dict(peak_friction=float(mu[k]), peak_friction_displacement_m=float(disp[k]),
                        steady_friction=float(np.nanmean(mu[last])), final_compaction=float(comp[-1]),
                        final_damage=float(dmg[-1]),
                        final_damage_relative=float(series.array("damage_relative")[-1]),
                        max_inertial_number=self.max_inertial,
                        max_inertial_number_tip_gap=self.max_inertial_tip,
                        tip_gap_at_shear_start_m=self.h_shear - self.tip_gap_offset,
                        quasi_static=bool(self.max_inertial <= 1e-3),
                        quasi_static_tip_gap=bool(self.max_inertial_tip <= 1e-3),
                        servo_rms_error_pa=float(np.sqrt(np.mean(err**2))), servo_max_error_pa=float(np.abs(err).max()),
                        servo_rms_error_relative=float(np.sqrt(np.mean(err**2)) / self.config["normal_stress"]))
        warn = []
        if self.max_inertial > 1e-3:
            warn.append(f"inertial number reached {self.max_inertial:.2e} > 1e-3: the shear is not quasi-static")
        if self.max_inertial_tip > 1e-3:
            warn.append(f"over the tooth-tip gap, where shear localises, it reached {self.max_inertial_tip:.2e} > 1e-3")
        if warn:
            out["warning"] = "; ".join(warn)
        return out

    def plots(self, run_dir: Path, series: SeriesWriter) -> None:
        from gouge_warp.io.plots import plot_curves

        sh = series.array("phase") == self.PHASES.index("shear")
        d = series.array("shear_displacement")[sh] * 1e3
        plot_curves(run_dir / "friction.png", d, {"friction tau/sigma_N": series.array("friction")[sh]},
                    xlabel="shear displacement (mm)", title="macroscopic friction")
        plot_curves(run_dir / "compaction.png", d, {"compaction": series.array("compaction")[sh]},
                    xlabel="shear displacement (mm)", title="compaction (thickness loss / thickness at shear start)")
        plot_curves(run_dir / "damage.png", d, {"damage (absolute)": series.array("damage")[sh],
                                                "damage (since shear start)": series.array("damage_relative")[sh]},
                    xlabel="shear displacement (mm)", title="average subgrain damage")
        plot_curves(run_dir / "servo.png", series.array("time"),
                    {"normal stress (MPa)": series.array("normal_stress") / 1e6,
                     "target (MPa)": series.array("target_stress") / 1e6}, xlabel="time (s)", title="normal-stress servo")

    def _maps(self, disp: float) -> None:
        """Damage map and force-chain picture now (written at once: nothing to keep for a resume)."""
        import matplotlib

        from gouge_warp.io.plots import plot_bodies

        q = self.state.body_q.numpy().copy()
        segs, force = self._force_chains()
        tag = f"{disp * 1e3:.2f}mm"
        plot_bodies(self.run_dir / f"damage_map_{tag}.png", self.model, q, self.damage.subgrain(self.state, True),
                    "damage since shear start", f"shear displacement {disp * 1e3:.2f} mm", vmin=0, vmax=1)
        if len(force):
            w = 0.3 + 3.0 * force / force.max()
            colours = matplotlib.colormaps["inferno"](force / force.max())
            plot_bodies(self.run_dir / f"force_chains_{tag}.png", self.model, q, None, "",
                        f"contact forces, {disp * 1e3:.2f} mm (max {force.max():.3g} N/m)", lines=[(segs, w, colours)])
