"""Brazilian test: a bonded disc of subgrains crushed between two platens (SCENARIOS.md A).

The platens are rigid walls moving toward each other, each at ``platen_velocity``. Optionally
two lateral walls apply a confining stress (a force servo on their x motion). Recorded: the
equivalent stress sigma_eq = axial force / D (Pa; the force is per metre of depth), the axial
strain (platen gap shortening / D), the diameter strain (shortening of the loaded diameter
between the two pole nodes / its length: the platen gap also holds the two pole overlaps; the
Young modulus comes from it, the platen one is reported beside it), damage, and
the number of broken bonds. Failure is the first stress drop of more than
``failure_drop`` (a fraction) below the running peak: the diametral strength is that peak and the
first-failure strain its strain. Loading goes on for ``post_failure_strain`` times the failure
strain (for the pictures of the broken disc), or stops at ``max_strain``, or, once the disc has
come apart, when the stress has stayed below ``unloaded_fraction`` of the peak for
``unloaded_strain`` of axial strain: nothing is left between the platens to load (at slow
loading a brittle disc can fly apart, and its fragments would only leave the grid's domain).
The summary's ``end_reason`` says which of the three ended the run.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from gouge_warp.analysis import young_modulus_hondros
from gouge_warp.config import Param

from .base import Observable, Phase, Scene
from .building import add_sample_bodies, box
from .run_folder import SeriesWriter


def has_failed(sigma: float, peak: float, failure_drop: float) -> bool:
    """Failure: the stress (Pa) more than failure_drop below its running peak (Pa)."""
    return sigma < (1.0 - failure_drop) * peak


def post_failure_end(peak_strain: float, post_failure_strain: float) -> float:
    """The axial strain a failed disc is loaded to: post_failure_strain past its peak's strain."""
    return peak_strain * (1.0 + post_failure_strain)


class BrazilianScene(Scene):
    name = "brazilian"
    # the series column and the parameter it runs to (`gouge-warp status`: how far a run got)
    progress_column = ("axial_strain", "max_strain")
    scene_params = [
        Param("disc_diameter", 200e-6, "m", 0, None, "disc diameter D"),
        Param("subgrain_size", 10e-6, "m", 0, None, "mean subgrain diameter d"),
        Param("platen_velocity", 1.0, "m/s", 0, 100, "velocity of each platen toward the centre (V1)"),
        Param("confinement_stress", 0.0, "Pa", 0, None, "lateral confining stress (0: none)", low_open=False),
        Param("max_strain", 0.05, "-", 0, 0.5, "stop at this axial strain"),
        Param("failure_drop", 0.3, "-", 0, 1, "failure: the stress falls by this fraction below its running peak"),
        Param("post_failure_strain", 0.5, "-", 0, 10, "keep loading after failure for this fraction of the failure strain",
              low_open=False),
        Param("unloaded_fraction", 0.01, "-", 0, 1,
              "after failure, stop once sigma_eq stays below this fraction of the peak (0: never)", low_open=False),
        Param("unloaded_strain", 2e-4, "-", 0, 0.5, "... for this much axial strain"),
        Param("record_strain", 2e-5, "-", 0, 0.01, "axial strain between records"),
        Param("poisson_ratio", 0.25, "-", -1, 0.5, "Poisson ratio assumed by the Hondros back-analysis"),
        Param("loaded_half_angle", None, "rad", 0, 1.5, "loaded arc half-angle for Hondros (None: measured)",
              nullable=True),
    ]
    common_overrides = dict(k_n=5.6e15, k_t=5.6e15, k_bond=5.6e15, t_bond=300e6, c_bond=300e6, gap_ini=4e-10)
    presets = {
        "reference": dict(platen_velocity=1e-3),
        "quick": dict(),
        "tiny": dict(disc_diameter=100e-6, subgrain_size=10e-6),
    }
    default_preset = "quick"
    # The platens load the disc through its pole vertices: after failure one subgrain corner
    # can carry the whole platen force, with overlaps near 30 % of a subgrain.
    overlap_fraction = 0.4
    persist = ("gap0", "pole_top", "pole_bottom", "diameter0", "peak", "peak_strain", "first_break_strain", "failed",
               "failure_record", "widths", "strain", "sigma", "snap_before", "unloaded_from")
    observables = (
        Observable("time", "s", lambda s: s.steps * s.sim.dt),
        Observable("axial_strain", "-", lambda s: s.strain),
        Observable("diameter_strain", "-", lambda s: s.diameter_strain),
        Observable("sigma_eq", "Pa", lambda s: s.sigma),
        Observable("force_top", "N/m", lambda s: s.force_top),
        Observable("force_bottom", "N/m", lambda s: s.force_bottom),
        Observable("damage", "-", lambda s: s.damage.sample(s.state)),
        Observable("broken_bonds", "-", lambda s: s.broken),
        Observable("lateral_stress", "Pa", lambda s: s.lateral_stress),
        Observable("kinetic_energy", "J/m", lambda s: s.kinetic_energy()),
    )
    # the platens close at platen_velocity throughout; failure is the first drop of the stress
    # failure_drop below its running peak
    phases = (
        Phase("loading", "the platens close, each at platen_velocity",
              ends=lambda s: has_failed(s.sigma, s.peak, s.config["failure_drop"])),
        Phase("post_failure", "the platens go on closing, to post_failure_strain past the failure strain",
              enter=lambda s: s._mark_failure()),
    )

    # the phase is the persisted failure flag (checkpoints written before phases resume as they were)
    @property
    def phase(self) -> str:
        return "post_failure" if getattr(self, "failed", False) else "loading"

    @phase.setter
    def phase(self, name: str) -> None:
        self.failed = name == "post_failure"

    # -- build --------------------------------------------------------------------------------
    def make_sample(self):
        from gouge_warp.geometry.presets import brazilian_sample

        c = self.config
        return brazilian_sample(disc_diameter=c["disc_diameter"], subgrain_size=c["subgrain_size"],
                                lattice_noise=c["lattice_noise"], seed=c["seed"], gap_ini=c["gap_ini"])

    def build(self, b, sample) -> None:
        c = self.config
        D = c["disc_diameter"]
        add_sample_bodies(b, sample, c["density"])
        allv = np.concatenate(sample.polygons)
        y_top, y_bot = allv[:, 1].max(), allv[:, 1].min()
        x_mid = 0.5 * (allv[:, 0].max() + allv[:, 0].min())
        w, t = 1.2 * D, 0.2 * D
        v = c["platen_velocity"]
        self.top = b.add_wall(box(x_mid - w / 2, y_top, x_mid + w / 2, y_top + t), motion="velocity",
                              velocity=(0.0, -v), name="top platen")
        self.bottom = b.add_wall(box(x_mid - w / 2, y_bot - t, x_mid + w / 2, y_bot), motion="velocity",
                                 velocity=(0.0, v), name="bottom platen")
        self.lateral = []
        if c["confinement_stress"] > 0:
            x_l, x_r = allv[:, 0].min(), allv[:, 0].max()
            h = 0.9 * (y_top - y_bot)
            y_c = 0.5 * (y_top + y_bot)
            self.lateral = [
                b.add_wall(box(x_l - t, y_c - h / 2, x_l, y_c + h / 2), motion="servo", name="left wall"),
                b.add_wall(box(x_r, y_c - h / 2, x_r + t, y_c + h / 2), motion="servo", name="right wall"),
            ]
        b.set_domain(x_mid - 0.8 * D, y_bot - 0.4 * D, x_mid + 0.8 * D, y_top + 0.4 * D)

    def start(self) -> None:
        c = self.config
        D = c["disc_diameter"]
        if self.lateral:
            # servo mass from the disc's stiffness: the lateral wall's own period under the
            # contact stiffness of the disc's side stays 20x the critical step
            k_side = 2 * self.law.k_n * c["subgrain_size"]
            # in critical time steps, not steps (tied to dt the mass went as dt^2, as the shear
            # servo's did): 14 dt_crit is the 20 steps it was at the default dt_safety 0.7
            mass = k_side * (14 * self.model.dt_critical) ** 2
            force = c["confinement_stress"] * D
            self.control.set_servo(self.lateral[0], force_x=force, mass=mass, damping=2 * math.sqrt(mass * k_side))
            self.control.set_servo(self.lateral[1], force_x=-force, mass=mass, damping=2 * math.sqrt(mass * k_side))
        self.D = D
        self.gap0 = self._platen_gap()
        # the pole nodes: the disc's highest and lowest contour nodes at the start
        y_nodes = self._node_y()
        dyn_nodes = np.flatnonzero(self.model.body_kinematic_np[self.model.node_body_np] == 0)
        self.pole_top = int(dyn_nodes[np.argmax(y_nodes[dyn_nodes])])
        self.pole_bottom = int(dyn_nodes[np.argmin(y_nodes[dyn_nodes])])
        self.diameter0 = self._diameter()
        self.peak = 0.0
        self.peak_strain = 0.0
        self.first_break_strain = float("nan")
        self.strain = 0.0
        self.sigma = 0.0
        self.snap_before = None
        self.widths: list[tuple[float, float]] = []
        self.failed = False
        self.failure_record = None
        self.unloaded_from = None  # axial strain where the stress last fell below unloaded_fraction

    def _mark_failure(self) -> None:
        # the modulus and the loaded half-angle come from the records before this one
        self.failure_record = len(self.widths) - 1

    def record_travel(self) -> tuple[float, float]:
        # the platens close at twice platen_velocity: a record every record_strain of D
        return self.config["record_strain"] * self.D, 2 * self.config["platen_velocity"]

    def restore_persisted(self, extra: dict) -> None:
        super().restore_persisted(extra)
        self.widths = [tuple(w) for w in self.widths]
        if self.snap_before is not None:
            self.snap_before = tuple(np.array(x, dtype=float) for x in self.snap_before)

    def _node_y(self) -> np.ndarray:
        q = self.state.body_q.numpy()
        return q[self.model.node_body_np, 1] + self.state.node_offset.numpy()[:, 1]

    def _diameter(self) -> float:
        """Length of the loaded diameter (m): the pole nodes' vertical distance. Unlike the
        platen gap it leaves out the two penalty overlaps at the poles."""
        y = self._node_y()
        return float(y[self.pole_top] - y[self.pole_bottom])

    def _platen_gap(self) -> float:
        q = self.state.body_q.numpy()
        return float(q[self.top, 1] - q[self.bottom, 1])

    # -- loop -----------------------------------------------------------------------------------
    def measure(self) -> None:
        f = self.state.body_f_last.numpy()
        ft, fb = float(f[self.top, 1]), -float(f[self.bottom, 1])  # compressive reactions (N/m)
        self.force_top, self.force_bottom = ft, fb
        self.strain = (self.gap0 - self._platen_gap()) / self.D
        self.diameter_strain = (self.diameter0 - self._diameter()) / self.diameter0
        self.sigma = 0.5 * (ft + fb) / self.D
        self.broken = broken = self.broken_bonds()
        if broken and math.isnan(self.first_break_strain):
            self.first_break_strain = self.strain
        if not self.failed and self.sigma > self.peak:
            self.peak, self.peak_strain = self.sigma, self.strain
            self.snap_before = self.state.body_q.numpy().copy(), self.damage.subgrain(self.state)
        self.lateral_stress = -float(f[self.lateral[0], 0]) / self.D if self.lateral else float("nan")
        self.widths.append((self.sigma, self._contact_width()))
        self._track_unloaded()

    def _track_unloaded(self) -> None:
        """The strain where the current stretch of a near-zero stress after failure began (None
        outside one): any record back above unloaded_fraction of the peak starts it anew."""
        if not (self.failed and self.sigma < self.config["unloaded_fraction"] * self.peak):
            self.unloaded_from = None
        elif self.unloaded_from is None:
            self.unloaded_from = self.strain

    def _contact_width(self) -> float:
        """Width (m) of the top platen's contact patch: the spread of the nodes touching it."""
        m = self.model
        # the slots loaded by the platen, then their nodes (a node holds one slot per partner,
        # so no node comes twice; flat arrays: the reshape and any() were a third of a record)
        c = self.state.contacts
        loaded = np.flatnonzero((c.slot_partner.numpy() == self.top) & (c.slot_lc.numpy() > 0))
        nodes = loaded // m.slots
        if len(nodes) < 2:
            return 0.0
        q = self.state.body_q.numpy()
        x = q[m.node_body_np[nodes], 0] + self.state.node_offset.numpy()[nodes, 0]
        return float(x.max() - x.min())

    @property
    def measured_half_angle(self) -> float:
        """Loaded half-angle from the contact width at about 40 % of the peak stress (the middle
        of the modulus fit window), never narrower than one subgrain."""
        pre = self.widths[: self.failure_record]
        if not pre:
            return math.asin(0.5 * self.config["subgrain_size"] / (0.5 * self.D))
        s_arr = np.array([s for s, _ in pre])
        w = pre[int(np.argmin(np.abs(s_arr - 0.4 * self.peak)))][1]
        w = max(w, self.config["subgrain_size"])
        return math.asin(min(0.99, 0.5 * w / (0.5 * self.D)))

    def done(self) -> bool:
        return self.end_reason() is not None

    def end_reason(self) -> str | None:
        """Why the run ends now ("post_failure_strain", "unloaded", "max_strain"), None while it goes on."""
        c = self.config
        if self.failed and self.strain >= post_failure_end(self.peak_strain, c["post_failure_strain"]):
            return "post_failure_strain"
        if self.unloaded_from is not None and self.strain - self.unloaded_from >= c["unloaded_strain"]:
            return "unloaded"
        if self.strain >= c["max_strain"]:
            return "max_strain"
        return None

    def progress_fraction(self) -> float:
        return min(1.0, self.strain / self.config["max_strain"])

    def progress_text(self) -> str:
        return f"strain {self.strain:.2e} sigma_eq {self.sigma / 1e6:.1f} MPa"

    @classmethod
    def progress_target(cls, config: dict, series: Path) -> dict | None:
        """max_strain is only where loading stops if the disc never fails; most discs end
        post_failure_strain past their peak. The records tell whether it failed (has_failed on
        the recorded values, the peak tracked as measure() does), and so where it ends."""
        target = super().progress_target(config, series)
        if target is None or not series.exists():
            return target
        import csv

        drop, after = config.get("failure_drop"), config.get("post_failure_strain")
        if drop is None or after is None:
            return target
        peak = peak_strain = 0.0
        failure = None
        with open(series, newline="") as f:
            for row in csv.DictReader(f):
                try:
                    sigma, strain = float(row["sigma_eq"]), float(row["axial_strain"])
                except (KeyError, TypeError, ValueError):  # (a row cut short by a running writer)
                    break
                if sigma > peak:
                    peak, peak_strain = sigma, strain
                if has_failed(sigma, peak, drop):
                    failure = strain
                    break
        if failure is None:
            return target | dict(sooner=True, note=f"or sooner: a disc that fails (sigma_eq {100 * drop:.0f} % "
                                                   f"below its peak) stops post_failure_strain = {after:g} past "
                                                   f"its peak's strain")
        end = post_failure_end(peak_strain, after)
        if end >= target["target"]:
            return target
        return dict(target=end, of="its end", sooner=True,
                    note=f"failed at axial_strain {failure:.4g} (peak {peak / 1e6:.1f} MPa at {peak_strain:.4g}); "
                         f"ends at post_failure_strain = {after:g} past the peak's strain, or sooner once unloaded")

    # -- products -------------------------------------------------------------------------------
    def summary(self, series: SeriesWriter) -> dict:
        strain, sigma = series.array("axial_strain"), series.array("sigma_eq")
        diameter = series.array("diameter_strain")
        if self.failure_record is not None:  # the modulus comes from the curve before failure
            strain, sigma = strain[: self.failure_record], sigma[: self.failure_record]
            diameter = diameter[: self.failure_record]
        alpha = self.config["loaded_half_angle"] or self.measured_half_angle
        self.half_angle = alpha
        # the modulus from the loaded diameter itself; the platen gap adds the two penalty
        # overlaps at the poles (a third of the shortening at 40 % of the peak), which ties the
        # modulus to k_n: reported beside it
        e = young_modulus_hondros(diameter, sigma, alpha, self.config["poisson_ratio"])
        e_platen = young_modulus_hondros(strain, sigma, alpha, self.config["poisson_ratio"])
        return dict(
            diametral_strength_pa=self.peak, first_failure_strain=self.peak_strain, failed=self.failed,
            first_break_strain=self.first_break_strain, young_modulus_pa=e["young_modulus_pa"],
            young_modulus_platen_pa=e_platen["young_modulus_pa"],
            young_modulus_assumptions=e["assumptions"] | dict(
                strain="loaded diameter (pole nodes)", fit_strain_from=e["fit_strain_from"],
                fit_strain_to=e["fit_strain_to"]),
            final_damage=float(series.array("damage")[-1]) if len(series.rows) else 0.0,
            n_subgrains=self.model.n_dynamic, n_bonds=self.model.n_bonds,
            n_bond_pairs=self.model.n_bond_pairs, d_over_D=self.config["subgrain_size"] / self.D,
            size_ratio=self.D / self.config["subgrain_size"], dt_s=self.sim.dt,
            platen_velocity=self.config["platen_velocity"], end_reason=self.end_reason(),
        )

    def plots(self, run_dir: Path, series: SeriesWriter) -> None:
        from gouge_warp.io.plots import plot_bodies, plot_curves

        strain = series.array("axial_strain")
        plot_curves(run_dir / "stress_strain.png", strain, {"sigma_eq (MPa)": series.array("sigma_eq") / 1e6},
                    xlabel="axial strain", title=f"Brazilian test, D = {self.D * 1e6:.0f} um")
        plot_curves(run_dir / "damage_strain.png", strain, {"damage": series.array("damage")},
                    xlabel="axial strain", title="average subgrain damage")
        dyn = self.model.body_kinematic_np == 0
        if self.snap_before is not None:
            q, d = self.snap_before
            plot_bodies(run_dir / "disc_peak.png", self.model, q, d, "damage", f"at the peak, strain {self.peak_strain:.2e}",
                        mask=dyn, vmin=0, vmax=1)
        q = self.state.body_q.numpy().copy()
        plot_bodies(run_dir / "disc_final.png", self.model, q, self.damage.subgrain(self.state), "damage",
                    f"final, strain {self.strain:.2e}", mask=dyn, vmin=0, vmax=1)
