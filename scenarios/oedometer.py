"""Oedometric test: breakable angular grains in a rigid box, compressed by the top wall
(SCENARIOS.md B).

The bottom and side walls are fixed; the top wall moves down. The vertical stress is the
resisting force on the top wall over the box width (Pa), averaged over the steps of each record
(one step's force rings with the packing's vibration). The vertical strain is measured from
the *zero-load height* h0: the wall's height at the start of the stretch of records over which
the vertical stress has stayed above ``contact_stress``, once that stretch is longer than
``load_confirm_strain`` of wall travel ("loaded"). Until then, and again if the stress falls
back below ``contact_stress`` (the packing collapsed and rearranged), h0 is searched anew and
the wall moves at ``approach_velocity``; while loaded it moves at ``wall_velocity`` (V2).

Why not "the height where the stress first exceeds contact_stress": the reference packing (10
grains in the box, solid fraction 0.48) touches the lid from the start and must compact by about
a third before it jams; on the way it jams and unjams (2 MPa over 1 um of travel, then zero),
and a wall meeting a free grain gives spikes of tens of MPa for a few steps. Measured from the
first touch, 6 % of strain ends before the grains are loaded (0.2 MPa, no damage, coarse preset).
The run stops at ``max_strain``. Damage maps are drawn at ``map_strains``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from gouge_warp.config import Param

from .base import Observable, Phase, Scene
from .building import add_sample_bodies, box, number_list
from .run_folder import SeriesWriter


def strain_from_height(wall_height: np.ndarray, h0: float | None) -> np.ndarray:
    """Vertical strain (h0 - h) / h0 of wall heights h (m); NaN above the zero-load height h0 (and
    everywhere when there is none), so that curves start at h0."""
    h = np.asarray(wall_height, dtype=float)
    if not h0:
        return np.full_like(h, np.nan)
    return np.where(h <= h0, (h0 - h) / h0, np.nan)


def values_at_strains(strain: np.ndarray, columns: dict[str, np.ndarray],
                      strains) -> dict[float, dict[str, float]]:
    """{e: {name: value of each column at the first record with strain >= e}} (NaN if never reached)."""
    out = {}
    for e in strains:
        hit = strain >= e  # NaN compares False
        k = int(np.argmax(hit)) if hit.any() else None
        out[e] = {name: (float(col[k]) if k is not None else float("nan")) for name, col in columns.items()}
    return out


class OedometerScene(Scene):
    name = "oedometer"
    # the series column and the parameter it runs to (`gouge-warp status`: how far a run got)
    progress_column = ("vertical_strain", "max_strain")
    scene_params = [
        Param("n_grains", 10, "-", 1, 100000, "number of grains", kind=int, low_open=False),
        Param("box_size", 100e-6, "m", 0, None, "side of the square box"),
        Param("grain_diameter", 25e-6, "m", 0, None, "median equivalent grain diameter"),
        Param("subgrain_size", 2e-6, "m", 0, None, "mean subgrain diameter"),
        Param("wall_velocity", 0.05, "m/s", 0, 100, "velocity of the top wall (V2)"),
        Param("approach_velocity", 0.5, "m/s", 0, 100, "top wall velocity while the packing carries no load"),
        Param("max_strain", 0.06, "-", 0, 0.5, "stop at this vertical strain"),
        Param("record_strain", 5e-5, "-", 0, 0.01, "vertical strain between records"),
        Param("contact_stress", 1e6, "Pa", 0, None, "vertical stress that defines the zero-load height"),
        Param("load_confirm_strain", 1e-3, "-", 0, 0.1, "wall travel (fraction of the box) over which the stress "
              "must stay above contact_stress to fix the zero-load height"),
        Param("map_strains", "0.02,0.04,0.06", kind=str, doc="comma-separated strains of the damage maps"),
    ]
    common_overrides = dict(k_n=2e15, k_t=2e15, k_bond=2e15, t_bond=300e6, c_bond=300e6, gap_ini=4e-10)
    presets = {
        "reference": dict(),
        "small": dict(n_grains=4, box_size=60e-6, grain_diameter=25e-6, subgrain_size=5e-6, wall_velocity=0.5,
                      max_strain=0.04, map_strains="0.02,0.04"),
        # the reference box and grains at twice the subgrain size and ten times V2: a CPU stand-in
        # (~380 subgrains, minutes) for the reference's curve, not the reference
        "coarse": dict(subgrain_size=4e-6, wall_velocity=0.5, approach_velocity=0.5),
        "grains20": dict(n_grains=20, box_size=150e-6),
        "grains40": dict(n_grains=40, box_size=200e-6),
    }
    default_preset = "reference"
    persist = ("h0", "strain", "stress", "map_strains", "loaded", "above")
    observables = (
        Observable("time", "s", lambda s: s.steps * s.sim.dt),
        Observable("wall_height", "m", lambda s: s.wall_height),
        Observable("vertical_strain", "-", lambda s: s.strain),
        Observable("vertical_stress", "Pa", lambda s: s.stress),
        Observable("damage", "-", lambda s: s.damage.sample(s.state)),
        Observable("broken_bonds", "-", lambda s: s.broken_bonds()),
        Observable("kinetic_energy", "J/m", lambda s: s.kinetic_energy()),
    )
    # The packing is loaded once the stress has stayed above contact_stress over
    # load_confirm_strain of travel (measure() counts the records); it is unloaded again when
    # the stress falls back below (the packing collapsed and rearranges).
    phases = (
        Phase("approach", "the top wall moves down at approach_velocity (or V2 if faster)",
              ends=lambda s: s.above >= s.confirm_records, enter=lambda s: s._unloaded()),
        Phase("loading", "the top wall moves down at wall_velocity (V2)",
              ends=lambda s: s.stress <= s.config["contact_stress"], enter=lambda s: s._loaded(), next="approach"),
    )

    # the phase is the persisted ``loaded`` flag (checkpoints written before phases resume as they were)
    @property
    def phase(self) -> str:
        return "loading" if getattr(self, "loaded", False) else "approach"

    @phase.setter
    def phase(self, name: str) -> None:
        self.loaded = name == "loading"

    def make_sample(self):
        from gouge_warp.geometry.presets import oedometer_sample

        c = self.config
        return oedometer_sample(n_grains=c["n_grains"], box_size=c["box_size"], grain_diameter=c["grain_diameter"],
                                subgrain_size=c["subgrain_size"], seed=c["seed"],
                                lattice_noise=c["lattice_noise"], gap_ini=c["gap_ini"])

    def build(self, b, sample) -> None:
        c = self.config
        L = c["box_size"]
        add_sample_bodies(b, sample, c["density"])
        t = 0.1 * L
        self.bottom = b.add_wall(box(-t, -t, L + t, 0.0), name="bottom wall")
        self.left = b.add_wall(box(-t, 0.0, 0.0, L + t), name="left wall")
        self.right = b.add_wall(box(L, 0.0, L + t, L + t), name="right wall")
        self.top = b.add_wall(box(0.0, L, L, L + t), motion="velocity", velocity=(0.0, -max(
            c["approach_velocity"], c["wall_velocity"])), name="top wall")
        b.set_domain(-t, -t, L + t, L + t)

    def start(self) -> None:
        c = self.config
        self.L = c["box_size"]
        self.h0 = None  # zero-load height, m (provisional until loaded)
        self.loaded = False
        self.above = 0  # consecutive records above contact_stress
        self.confirm_records = max(1, int(np.ceil(c["load_confirm_strain"] / c["record_strain"])))
        self.strain = 0.0
        self.stress = 0.0
        self.map_strains = number_list(c["map_strains"], "map_strains")
        self._maps_all = list(self.map_strains)

    def record_travel(self) -> tuple[float, float]:
        return self.config["record_strain"] * self.L, self.config["wall_velocity"]

    def _set_wall_speed(self) -> None:
        """V2 while the packing carries load, approach_velocity (if faster) while it does not."""
        c = self.config
        v = c["wall_velocity"] if self.loaded else max(c["approach_velocity"], c["wall_velocity"])
        self.control.set_wall_velocity(self.top, 0.0, -v, 0.0)
        self.control.push()

    def _loaded(self) -> None:
        self.log.info("loaded: zero-load height %.6g m (stress above %g Pa over %d records); the wall "
                      "now moves at V2 = %g m/s", self.h0, self.config["contact_stress"], self.above,
                      self.config["wall_velocity"])
        self._set_wall_speed()

    def _unloaded(self) -> None:
        self.log.info("unloaded at wall height %.6g m (stress %.3g Pa): the packing collapsed, the "
                      "zero-load height is searched again", self.wall_height, self.stress)
        self.map_strains = list(self._maps_all)
        self._set_wall_speed()

    def _wall_height(self) -> float:
        q = self.state.body_q.numpy()
        return float(q[self.top, 1] - self.model.q0_np[self.top, 1] + self.L)

    def measure(self) -> None:
        # the mean over the record's steps: one step's force rings with the packing's vibration
        f = self.state.mean_force()
        self.state.reset_mean_force()
        self.wall_height = h = self._wall_height()
        self.stress = float(f[self.top, 1]) / self.L
        if self.stress > self.config["contact_stress"]:
            self.h0 = h if self.h0 is None else self.h0
            self.above += 1
        else:  # not (or no longer) carrying load: the zero-load height is still ahead
            self.h0, self.above = None, 0
        self.strain = 0.0 if self.h0 is None else (self.h0 - h) / self.h0

    def after_record(self) -> None:
        while self.loaded and self.map_strains and self.strain >= self.map_strains[0]:
            self._damage_map(self.map_strains.pop(0))

    def _damage_map(self, strain: float) -> None:
        from gouge_warp.io.plots import plot_bodies

        plot_bodies(self.run_dir / f"damage_map_{strain:.3f}.png", self.model, self.state.body_q.numpy().copy(),
                    self.damage.subgrain(self.state), "damage", f"vertical strain {strain:.3f}", vmin=0, vmax=1)

    def done(self) -> bool:
        # safety net: the wall never travels more than the box height
        return (self.loaded and self.strain >= self.config["max_strain"]) or self._wall_height() < 0.2 * self.L

    def progress_fraction(self) -> float:
        return min(1.0, self.strain / self.config["max_strain"])

    def progress_text(self) -> str:
        return f"strain {self.strain:.3f} stress {self.stress / 1e6:.1f} MPa"

    def final_strain(self, series: SeriesWriter) -> np.ndarray:
        """Vertical strain of every record against the final zero-load height (the series column
        holds the strain against the height known at that record; they differ only before the
        packing is loaded); NaN before the zero-load height, so that plots start there."""
        return strain_from_height(series.array("wall_height"), self.h0)

    def summary(self, series: SeriesWriter) -> dict:
        strain, stress, dmg = self.final_strain(series), series.array("vertical_stress"), series.array("damage")
        at = {}
        for e, v in values_at_strains(strain, {"stress": stress, "damage": dmg},
                                      (0.01, 0.02, 0.03, 0.04, 0.05, 0.06)).items():
            if np.isfinite(v["stress"]):  # only the strains reached
                at[f"stress_at_{e:.2f}_pa"] = v["stress"]
                at[f"damage_at_{e:.2f}"] = v["damage"]
        return dict(zero_load_height_m=self.h0, zero_load_confirmed=self.loaded, final_strain=self.strain,
                    final_stress_pa=self.stress,
                    final_damage=float(dmg[-1]) if len(dmg) else 0.0, n_grains=self.sample.n_grains,
                    n_subgrains=self.model.n_dynamic, n_bonds=self.model.n_bonds, dt_s=self.sim.dt,
                    solid_fraction=self.sample.solid_fraction, **at)

    def plots(self, run_dir: Path, series: SeriesWriter) -> None:
        from gouge_warp.io.plots import plot_bodies, plot_curves

        strain = self.final_strain(series)
        plot_curves(run_dir / "stress_strain.png", strain, {"vertical stress (MPa)": series.array("vertical_stress") / 1e6},
                    xlabel="vertical strain", title=f"oedometer, {self.sample.n_grains} grains")
        plot_curves(run_dir / "damage_strain.png", strain, {"damage": series.array("damage")},
                    xlabel="vertical strain", title="average subgrain damage")
        plot_bodies(run_dir / "damage_map_final.png", self.model, self.state.body_q.numpy().copy(),
                    self.damage.subgrain(self.state), "damage", f"final, strain {self.strain:.3f}", vmin=0, vmax=1)
