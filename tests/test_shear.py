"""Direct shear scene: the servo, friction and compaction definitions, periodicity, teeth."""

import numpy as np
import pytest

from gouge_warp.geometry.sample import Sample
from gouge_warp.scenarios.runner import run_scene
from gouge_warp.scenarios.shear import ShearScene

L, H, W = 1e-3, 0.2e-3, 0.4e-3  # period, block height and width (m)


def box(x0, y0, x1, y1):
    return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], dtype=float)


class BlockScene(ShearScene):
    """One rigid block between two flat periodic walls: a Coulomb slider under the servo."""

    shift = 0.0

    def make_sample(self):
        x0 = 0.3 * L + self.shift
        return Sample(
            polygons=[box(x0, 0.0, x0 + W, H)], grain_id=np.zeros(1, np.int32), bonds=np.zeros((0, 2), np.int32),
            bond_length=np.zeros(0), grain_outlines=[box(x0, 0.0, x0 + W, H)],
            domain=dict(x0=0.0, x1=L, y0=0.0, y1=H, periodic_x=True),
            walls={"bottom_block": box(self.shift, -0.1e-3, L + self.shift, 0.0),
                   "top_block": box(self.shift, H + 1e-6, L + self.shift, H + 0.1e-3)},
            solid_fraction=W / L, info={"layer": {"layer_thickness": H}})


SLIDER = dict(period_length=L, block_thickness=0.1e-3, normal_stress=20e6, shear_velocity=0.1,
              shear_displacement=4e-6, record_displacement=0.1e-6, approach_velocity=0.5, ramp_time=2e-5,
              hold_window=4e-6, max_hold_time=6e-5, map_displacements="", d50=W, snapshot_every=0, mu_p=0.5)


def run_block(tmp_path, device, name="run", shift=0.0, **kw):
    cfg = BlockScene.configure("reference", None, SLIDER | {"device": device} | kw)
    scene = BlockScene(cfg)
    scene.shift = shift
    summary = run_scene(scene, tmp_path / name, progress=False)
    data = np.genfromtxt(tmp_path / name / "series.csv", delimiter=",", names=True)
    return scene, summary, data


def test_block_slider_friction_is_mu_and_servo_holds(tmp_path, device):
    scene, summary, data = run_block(tmp_path, device)
    shear = data["phase"] == ShearScene.PHASES.index("shear")
    assert shear.sum() > 10
    mu = data["friction"][shear]
    last = data["shear_displacement"][shear] >= 0.6 * data["shear_displacement"][shear][-1]
    # once sliding, the friction the scene measures is the contact friction
    assert np.mean(mu[last]) == pytest.approx(0.5, rel=0.02)
    assert summary["steady_friction"] == pytest.approx(0.5, rel=0.02)
    # a rigid block does not compact
    assert abs(summary["final_compaction"]) < 1e-3
    # the servo holds sigma_N within the stated tolerance (5 %) while shearing
    assert summary["servo_rms_error_relative"] < 0.05
    err = np.abs(data["servo_error"][shear]) / 20e6
    assert err.max() < 0.1


class ProbeScene(BlockScene):
    """The block slider stepped one step at a time, its top reaction read after every step."""

    def start(self):
        super().start()
        self.probe, self.pairs = [], []
        step = self.sim.step

        def run(state, control, n, dt=None):
            for _ in range(n):
                step(state, control, dt)
                self.probe.append(state.body_f_last.numpy()[self.top].astype(np.float64))

        self.sim.run = run

    def measure(self):
        steps = np.array(self.probe)
        super().measure()
        self.pairs.append((self.sigma, self.tau, steps[:, 1].mean() / self.L, -steps[:, 0].mean() / self.L,
                           steps[-1, 1] / self.L))
        self.probe = []


def test_stresses_are_the_mean_over_the_record(tmp_path, device):
    """sigma_N and tau of a record are the means of the top block's reaction over the record's
    steps (as the oedometer's wall stress), not the last step's: one step's reaction rings with the
    contacts' vibration."""
    cfg = BlockScene.configure("reference", None, SLIDER | {"device": device, "shear_displacement": 1e-6})
    scene = ProbeScene(cfg)
    run_scene(scene, tmp_path / "probe", progress=False)
    sigma, tau, sigma_mean, tau_mean, sigma_last = np.array(scene.pairs).T
    assert len(sigma) > 10
    scale = SLIDER["normal_stress"]
    np.testing.assert_allclose(sigma, sigma_mean, rtol=0, atol=1e-9 * scale)
    np.testing.assert_allclose(tau, tau_mean, rtol=0, atol=1e-9 * scale)
    # the two differ on this case, so the check above tells them apart
    loaded = sigma_mean > 0.1 * scale
    assert np.abs(sigma_last - sigma_mean)[loaded].max() > 1e-6 * scale


def test_half_period_shift_gives_the_same_friction(tmp_path):
    _, _, a = run_block(tmp_path, "cpu", "a")
    _, _, b = run_block(tmp_path, "cpu", "b", shift=0.5 * L)
    assert a.shape == b.shape
    for name in ("friction", "normal_stress", "layer_thickness"):
        assert np.allclose(a[name], b[name], rtol=1e-6, atol=1e-9 * np.nanmax(np.abs(a[name])), equal_nan=True), name


def test_no_body_leaves_the_periodic_domain(tmp_path, device):
    scene, _, _ = run_block(tmp_path, device, shear_velocity=1.0, shear_displacement=20e-6, record_displacement=1e-6)
    q = scene.state.body_q.numpy()
    dyn = scene.model.body_kinematic_np == 0
    assert np.all((q[dyn, 0] >= 0.0) & (q[dyn, 0] < L))


def test_teeth_no_tunnelling_at_reference_velocity(tmp_path, device):
    """A short shear of the small gouge at V3 = 1 m/s: no node goes deep into a tooth or a grain."""
    cfg = ShearScene.configure("small", None, dict(device=device, shear_velocity=1.0, shear_displacement=10e-6,
                                                   ramp_time=5e-6, hold_window=2e-6, max_hold_time=1e-5,
                                                   record_displacement=1e-6, map_displacements="",
                                                   snapshot_every=0))
    scene = ShearScene(cfg)
    summary = run_scene(scene, tmp_path / "teeth", progress=False)
    deepest = -float(scene.state.min_gap.numpy()[0])
    assert deepest < 0.05 * cfg["subgrain_size"]
    # the tip gap is narrower than the mean free thickness: its inertial number is the higher one
    layer = scene.sample.info["layer"]
    ratio = summary["max_inertial_number_tip_gap"] / summary["max_inertial_number"]
    assert ratio > 1.0 and summary["tip_gap_at_shear_start_m"] < summary["shear_start_thickness_m"]
    # both inertial numbers are judged: the tip gap's warns on its own (the mean can hide it)
    tip = summary["max_inertial_number_tip_gap"]
    assert summary["quasi_static_tip_gap"] == (tip <= 1e-3)
    assert ("tooth-tip gap" in summary.get("warning", "")) == (tip > 1e-3)
    assert layer["tip_to_tip"] < layer["layer_thickness"]


def hexagon(cx, cy, r, angle):
    a = angle + np.arange(6) * np.pi / 3
    return np.stack([cx + r * np.cos(a), cy + r * np.sin(a)], axis=1)


class PackingScene(ShearScene):
    """An elastic packing: 32 rigid hexagons (unbreakable, no bonds) on a 8 x 4 grid with random
    orientations between flat periodic walls."""

    R = 20e-6

    def make_sample(self):
        rng = np.random.default_rng(3)
        pitch, nx, ny = 2.2 * self.R, 8, 4
        period, height = nx * pitch, ny * pitch
        polys = [hexagon((i + 0.5) * pitch, (j + 0.5) * pitch, self.R, rng.uniform(0, np.pi / 3))
                 for j in range(ny) for i in range(nx)]
        return Sample(
            polygons=polys, grain_id=np.arange(len(polys), dtype=np.int32), bonds=np.zeros((0, 2), np.int32),
            bond_length=np.zeros(0), grain_outlines=polys,
            domain=dict(x0=0.0, x1=period, y0=0.0, y1=height, periodic_x=True),
            walls={"bottom_block": box(0.0, -50e-6, period, 0.0), "top_block": box(0.0, height + 1e-6, period, height + 50e-6)},
            solid_fraction=len(polys) * 1.5 * np.sqrt(3) * self.R**2 / (period * height),
            info={"layer": {"layer_thickness": height}})


def test_servo_holds_sigma_n_on_an_elastic_packing(tmp_path, device):
    """Multi-body contacts under the servo (the block slider has one face): sigma_N settles within
    the stated tolerance (servo_tolerance, 5 %) before shear, holds it on average while the packing
    shears and rearranges, and its RMS tracking error stays within 5 %."""
    target = 5e6
    cfg = PackingScene.configure("reference", None, dict(
        device=device, period_length=8 * 2.2 * PackingScene.R, block_thickness=50e-6, normal_stress=target,
        k_n=2e13, k_t=2e13, mu_p=0.5, shear_velocity=0.2, shear_displacement=15e-6, record_displacement=0.25e-6,
        approach_velocity=0.5, ramp_time=1e-5, hold_window=3e-6, max_hold_time=5e-5, map_displacements="",
        d50=2 * PackingScene.R, snapshot_every=0))
    scene = PackingScene(cfg)
    summary = run_scene(scene, tmp_path / "packing", progress=False)
    data = np.genfromtxt(tmp_path / "packing" / "series.csv", delimiter=",", names=True)
    hold = data["phase"] == ShearScene.PHASES.index("hold")
    shear = data["phase"] == ShearScene.PHASES.index("shear")
    assert hold.sum() >= 1 and shear.sum() > 20
    first_shear = np.argmax(shear)
    assert abs(data["normal_stress"][first_shear - 1] - target) <= 0.05 * target  # settled when the hold ended
    assert abs(np.mean(data["normal_stress"][shear]) - target) <= 0.02 * target  # no drift under shear
    assert summary["servo_rms_error_relative"] < 0.05
    # The packing between flat walls carries little shear: peak friction 0.024, steady -0.04
    # (the rows roll and unload) since free contacts neither glue nor exceed Coulomb through their
    # dampers; 0.09 / 0.08 before, most of it the dampers' pull. Still a real shear load:
    assert summary["peak_friction"] > 0.01
    # flat walls: the tip gap is the layer itself
    assert summary["max_inertial_number_tip_gap"] == pytest.approx(summary["max_inertial_number"], rel=1e-12)
