"""Bad input: every case names what is wrong and, where there is one, the allowed range.

``pytest -k bad_input`` selects these. Each case of the matrix is (what, callable, exception
type, regex the message must match); the CLI cases check the exit status 2, the
``gouge-warp: error:`` line and that no run folder was left behind.
"""

import argparse
import math
import re

import numpy as np
import pytest
from scenes import rect

from gouge_warp import cli
from gouge_warp.config import common_params, parse_set, read_config_file, resolve
from gouge_warp.errors import GeometryError
from gouge_warp.geometry.presets import brazilian_sample, shear_sample
from gouge_warp.laws import ContactLaw
from gouge_warp.model import ContactOptions, ModelBuilder
from gouge_warp.scenarios.brazilian import BrazilianScene
from gouge_warp.scenarios.oedometer import OedometerScene
from gouge_warp.scenarios.runner import Runner
from gouge_warp.scenarios.shear import ShearScene
from gouge_warp.simulator import Simulator

A = 20e-6
LAW = dict(k_n=1e15, k_t=1e15)
BOWTIE = [(0, 0), (A, A), (A, 0), (0, A)]  # symmetric: its signed area is exactly 0
SKEWED_BOWTIE = [(0, 0), (2 * A, 0), (0, -A), (A, A)]  # its signed area is negative
SMALL_SHEAR = dict(n_grains=6, d50=180e-6, subgrain_size=60e-6, layer_thickness=0.3e-3, period_length=1.0e-3,
                   tooth_height=0.1e-3, tooth_spacing=1.0e-3, tooth_base_width=0.4e-3, tooth_tip_width=0.1e-3,
                   block_thickness=0.2e-3)  # the shear scene's "small" preset


# -- what the cases call ------------------------------------------------------------------------------
def brazilian(**overrides):
    return BrazilianScene.configure(None, None, overrides)


def build_scene(cls, preset, **overrides):
    """Configure and build a scene; the geometry checks come before anything heavy."""
    Runner(cls(cls.configure(preset, None, dict(device="cpu") | overrides))).build()


def add_body(vertices, name="grain 7", **kw):
    ModelBuilder().add_body(vertices, name=name, **kw)


def simulator(**kw):
    b = ModelBuilder()
    b.add_body(rect(0, 0, A, A), name="lower block")
    b.add_body(rect(0, A, A, A), name="upper block")
    Simulator(b.finalize(ContactLaw(**LAW), device="cpu"), **kw)


def long_body_in_short_period():
    b = ModelBuilder(periodic_x=(0.0, 3 * A))
    b.add_body(rect(0, 0, 2 * A, A), name="long grain")
    b.finalize(ContactLaw(**LAW), device="cpu")


def misfit_periodic_wall():
    ModelBuilder(periodic_x=(0.0, 10 * A)).add_wall(rect(5 * A, 0, 9 * A, A), name="floor", periodic_span=True)


def bonds_without_bonded_law():
    b = ModelBuilder()
    b.add_body(rect(0, 0, A, A))
    b.add_body(rect(0, A, A, A))
    b.add_bonds([(0, 1)])
    b.finalize(ContactLaw(**LAW), device="cpu")


def bonds(pair, wall=False):
    b = ModelBuilder()
    b.add_body(rect(0, 0, A, A))
    if wall:
        b.add_wall(rect(0, -A, 4 * A, A))
    b.add_bonds([pair])


def add_bodies(polygons, **kw):
    """Three squares side by side, the one at index 1 replaced by ``polygons`` where given."""
    v = np.stack([rect(2 * k * A, 0, A, A) for k in range(3)])
    b = ModelBuilder()
    b.add_body(rect(0, 4 * A, A, A))
    b.add_bodies(v if polygons is None else np.concatenate([v[:1], [polygons], v[2:]]), **kw)


def bond_list(pairs):
    b = ModelBuilder()
    for k in range(3):
        b.add_body(rect(2 * k * A, 0, A, A))
    b.add_wall(rect(0, -2 * A, 6 * A, A))
    b.add_bonds(pairs)


def huge_grid(cell_capacity):
    """Two squares in a 45 mm domain: 2e7 cells of 10 um (the int32 grid items allow 106 each)."""
    b = ModelBuilder()
    b.add_body(rect(0, 0, A, A))
    b.add_body(rect(0, 2 * A, A, A))
    b.set_domain(0.0, 0.0, 0.045, 0.045)
    b.finalize(ContactLaw(**LAW), device="cpu", options=ContactOptions(cell_capacity=cell_capacity))


def case(what, call, error, pattern):
    return pytest.param(call, error, pattern, id=what)


CASES = [
    # -- scene configuration (Scene.configure: defaults, preset, file, --set) ---------------------------
    case("negative normal stiffness", lambda: brazilian(k_n=-1), ValueError,
         r"k_n = -1 is out of range: allowed \(0, inf\) Pa/m"),
    case("zero tangential stiffness", lambda: brazilian(k_t=0), ValueError,
         r"k_t = 0 is out of range: allowed \(0, inf\) Pa/m"),
    case("zero bond stiffness", lambda: brazilian(k_bond=0.0), ValueError,
         r"k_bond = 0.0 is out of range: allowed \(0, inf\) Pa/m"),
    case("negative friction", lambda: brazilian(mu_p=-0.1), ValueError,
         r"mu_p = -0.1 is out of range: allowed \[0, 10\]"),
    case("friction above 10", lambda: brazilian(mu_p=12), ValueError,
         r"mu_p = 12 is out of range: allowed \[0, 10\]"),
    case("zero density", lambda: brazilian(density=0), ValueError,
         r"density = 0 is out of range: allowed \(0, inf\) kg/m\^3"),
    case("negative density", lambda: brazilian(density=-2700), ValueError,
         r"density = -2700 is out of range: allowed \(0, inf\) kg/m\^3"),
    case("zero dt_safety", lambda: brazilian(dt_safety=0), ValueError,
         r"dt_safety = 0 is out of range: allowed \(0, 1\]"),
    case("dt_safety above 1", lambda: brazilian(dt_safety=2), ValueError,
         r"dt_safety = 2 is out of range: allowed \(0, 1\]"),
    case("damping ratio of 1", lambda: brazilian(gamma=1.0), ValueError,
         r"gamma = 1.0 is out of range: allowed \[0, 0.99\]"),
    case("negative tensile strength", lambda: brazilian(t_bond=-1), ValueError,
         r"t_bond = -1 is out of range: allowed \[0, inf\) Pa"),
    case("stiffness not a number", lambda: brazilian(k_n="stiff"), ValueError,
         r"k_n must be a number \(normal contact stiffness, \(0, inf\) Pa/m\), got 'stiff'"),
    case("stiffness NaN", lambda: brazilian(k_n=math.nan), ValueError, r"k_n must be finite \(.*\(0, inf\) Pa/m\)"),
    case("non-integer seed", lambda: brazilian(seed=1.5), ValueError, r"seed must be an integer"),
    case("C_bond without k_bond", lambda: brazilian(k_bond=None), ValueError,
         r"k_bond must be given \(bond normal stiffness in tension, \(0, inf\) Pa/m\)"),
    case("typo in a key", lambda: brazilian(k_nn=1), ValueError, r"unknown parameter 'k_nn'; did you mean k_n"),
    case("typo in a file key", lambda: BrazilianScene.configure(None, {"platen_velocty": 1.0}, None), ValueError,
         r"unknown parameter 'platen_velocty'; did you mean platen_velocity"),
    case("typo through resolve", lambda: resolve(common_params(), {"dt_safty": 0.5}), ValueError,
         r"unknown parameter 'dt_safty'; did you mean dt_safety"),
    case("unknown preset", lambda: BrazilianScene.configure("huge"), ValueError,
         r"unknown preset 'huge' for scene brazilian \(choose from"),
    case("unknown precision", lambda: brazilian(precision="float16"), ValueError,
         r"precision must be one of \['float64', 'float32'\], got 'float16'"),
    case("unknown device", lambda: BrazilianScene(brazilian(device="tpu")), ValueError,
         r"device must be 'cpu', 'cuda', 'cuda:N' or 'auto', got 'tpu'"),
    case("zero check interval", lambda: brazilian(check_interval=0), ValueError,
         r"check_interval = 0 is out of range: allowed \[1, inf\) steps"),
    case("platen at rest", lambda: brazilian(platen_velocity=0), ValueError,
         r"platen_velocity = 0 is out of range: allowed \(0, 100\] m/s"),
    case("no grains", lambda: OedometerScene.configure(None, None, {"n_grains": 0}), ValueError,
         r"n_grains = 0 is out of range: allowed \[1, 100000\]"),
    case("negative period", lambda: ShearScene.configure(None, None, {"period_length": -1e-3}), ValueError,
         r"period_length = -0.001 is out of range: allowed \(0, inf\) m"),
    case("--set without '='", lambda: parse_set(["k_n"]), ValueError, r"--set expects name=value, got 'k_n'"),
    # -- contact law ------------------------------------------------------------------------------------
    case("law: negative k_n", lambda: ContactLaw(k_n=-1), ValueError, r"k_n must be in \(0, inf\), got -1"),
    case("law: zero k_t", lambda: ContactLaw(k_t=0), ValueError, r"k_t must be in \(0, inf\), got 0"),
    case("law: k_n not a number", lambda: ContactLaw(k_n="stiff"), ValueError,
         r"k_n must be a number in \(0, inf\), got 'stiff'"),
    case("law: negative friction", lambda: ContactLaw(mu_p=-0.5), ValueError, r"mu_p must be in \[0, 10\], got -0.5"),
    case("law: damping ratio of 1", lambda: ContactLaw(gamma=1.0), ValueError,
         r"gamma must be in \[0, 1\) \(normalised damping ratio\), got 1.0"),
    case("law: C_bond without k_bond", lambda: ContactLaw(c_bond=1e8), ValueError,
         r"needs k_bond, t_bond and c_bond together; missing k_bond, t_bond"),
    case("law: zero bond stiffness", lambda: ContactLaw(k_bond=0.0, t_bond=1e8, c_bond=1e8), ValueError,
         r"k_bond must be in \(0, inf\), got 0.0"),
    case("law: negative gap_ini", lambda: ContactLaw(gap_ini=-1e-9), ValueError, r"gap_ini must be in \[0, inf\)"),
    case("law: unknown key", lambda: ContactLaw.from_dict({"kn": 1e15}), ValueError,
         r"unknown contact-law parameter\(s\) \['kn'\]; allowed:"),
    # -- invalid polygons, rejected by the builder with the body named ---------------------------------
    case("self-intersecting polygon", lambda: add_body(BOWTIE), GeometryError,
         r"^grain 7: polygon is not simple \(Self-intersection"),
    case("self-intersecting, negative area", lambda: add_body(SKEWED_BOWTIE), GeometryError,
         r"^grain 7: polygon is not simple"),
    case("clockwise polygon", lambda: add_body(rect(0, 0, A, A)[::-1]), GeometryError,
         r"^grain 7: vertices are clockwise; give them counter-clockwise"),
    case("zero-area polygon", lambda: add_body([(0, 0), (A, 0), (2 * A, 0)]), GeometryError,
         r"^grain 7: polygon has zero area"),
    case("duplicate vertices", lambda: add_body([(0, 0), (A, 0), (A, 0), (A, A), (0, A)]), GeometryError,
         r"^grain 7: duplicate consecutive vertices at index 1"),
    case("NaN vertex", lambda: add_body([(0, 0), (A, math.nan), (0, A)]), GeometryError,
         r"^grain 7: vertices contain NaN or inf"),
    case("two vertices", lambda: add_body([(0, 0), (A, 0)]), GeometryError,
         r"^grain 7: vertices must be an \(n >= 3, 2\) array"),
    case("unnamed body is numbered", lambda: ModelBuilder().add_body(rect(0, 0, A, A)[::-1]), GeometryError,
         r"^body 0: vertices are clockwise"),
    case("clockwise wall", lambda: ModelBuilder().add_wall(rect(0, 0, A, A)[::-1], name="left wall"), GeometryError,
         r"^left wall: vertices are clockwise"),
    case("zero density body", lambda: add_body(rect(0, 0, A, A), density=0.0), ValueError,
         r"density of grain 7 must be in \(0, inf\) kg/m\^3"),
    # add_bodies checks them together, and names the first bad one as add_body would
    case("add_bodies: clockwise polygon", lambda: add_bodies(rect(2 * A, 0, A, A)[::-1]), GeometryError,
         r"^body 2: vertices are clockwise"),
    case("add_bodies: self-intersecting polygon", lambda: add_bodies(np.array(BOWTIE) + [2 * A, 0]),
         GeometryError, r"^body 2: polygon is not simple"),
    case("add_bodies: NaN vertex", lambda: add_bodies(np.where(np.eye(4, 2, dtype=bool), math.nan, rect(2 * A, 0, A, A))),
         GeometryError, r"^body 2: vertices contain NaN or inf"),
    case("add_bodies: one density zero", lambda: add_bodies(None, density=[2700.0, 0.0, 2700.0]), ValueError,
         r"density of body 2 must be in \(0, inf\) kg/m\^3"),
    case("add_bodies: a velocity per body of the wrong shape", lambda: add_bodies(None, velocity=np.zeros((3, 3))),
         ValueError, r"add_bodies: velocity must be one value or one per body, shape \(2,\) or \(3, 2\), got \(3, 3\)"),
    case("add_bodies: not an (m, n, 2) array", lambda: ModelBuilder().add_bodies(rect(0, 0, A, A)), GeometryError,
         r"add_bodies: vertices must be an \(m, n >= 3, 2\) array, got shape \(4, 2\)"),
    # -- builder, options, model -------------------------------------------------------------------------
    case("unknown wall motion", lambda: ModelBuilder().add_wall(rect(0, 0, A, A), motion="spin", name="platen"),
         ValueError, r"motion of platen must be 'fixed', 'velocity' or 'servo', got 'spin'"),
    case("bond to a wall", lambda: bonds((0, 1), wall=True), ValueError, r"bond pair \(0, 1\): walls cannot be bonded"),
    case("bond of a body with itself", lambda: bonds((0, 0)), ValueError,
         r"bond pair \(0, 0\) must name two different existing bodies \(0\.\.0\)"),
    case("the first bad pair of a list is named (out of range)", lambda: bond_list([(0, 1), (1, 7), (0, 3)]),
         ValueError, r"bond pair \(1, 7\) must name two different existing bodies \(0\.\.3\)"),
    case("the first bad pair of a list is named (a wall)", lambda: bond_list([(0, 1), (2, 3), (1, 9)]),
         ValueError, r"bond pair \(2, 3\): walls cannot be bonded"),
    case("bonds without a bonded law", bonds_without_bonded_law, ValueError,
         r"bond pairs were declared but the contact law has no bonds \(give k_bond, t_bond, c_bond\)"),
    case("cell capacity past the int32 grid", lambda: huge_grid(128), ValueError,
         r"ContactOptions.cell_capacity = 128: 20250000 grid cells of 128 segments are more than 2\^31 - 1 items; "
         r"at most 106 here"),
    case("zero steps per graph", lambda: simulator(graph_steps=0), ValueError,
         r"graph_steps must be an integer in \[1, 4096\] \(steps per captured graph\), got 0"),
    case("inverted domain", lambda: ModelBuilder().set_domain(1.0, 0.0, 0.0, 1.0), ValueError,
         r"domain must have x1 > x0 and y1 > y0"),
    case("zero period", lambda: ModelBuilder(periodic_x=(0.0, 0.0)), ValueError,
         r"periodic_x must be \(x0, length > 0\) in m"),
    case("NaN gravity", lambda: ModelBuilder(gravity=(0.0, math.nan)), ValueError,
         r"gravity must be two finite numbers \(m/s\^2\)"),
    case("free body over half the period", long_body_in_short_period, GeometryError,
         r"^long grain: a free body .* m across is larger than half the period"),
    case("periodic wall narrower than the period", misfit_periodic_wall, GeometryError,
         r"^floor: periodic_span wall is .* m wide, the period is"),
    case("no bodies", lambda: ModelBuilder().finalize(device="cpu"), ValueError, r"the model has no bodies"),
    case("unknown precision (builder)", lambda: ModelBuilder().finalize(precision="float16"), ValueError,
         r"precision must be one of \('float64', 'float32'\), got 'float16'"),
    case("zero contact slots", lambda: ContactOptions(slots_per_node=0), ValueError,
         r"slots_per_node must be an integer in \[1, 16\], got 0"),
    case("negative skin", lambda: ContactOptions(skin=-1e-7), ValueError,
         r"skin must be a positive length in m or None"),
    case("tiny cell capacity", lambda: ContactOptions(cell_capacity=2), ValueError,
         r"cell_capacity must be an integer in \[4, 4096\] or None, got 2"),
    case("negative node list capacity", lambda: ContactOptions(node_list_capacity=-1), ValueError,
         r"node_list_capacity must be an integer in \[0, 256\] \(0: no node lists\), got -1"),
    case("huge node list capacity", lambda: ContactOptions(node_list_capacity=257), ValueError,
         r"node_list_capacity must be an integer in \[0, 256\] \(0: no node lists\), got 257"),
    case("fractional node list capacity", lambda: ContactOptions(node_list_capacity=2.5), ValueError,
         r"node_list_capacity must be an integer in \[0, 256\] \(0: no node lists\), got 2.5"),
    # -- time step ------------------------------------------------------------------------------------
    case("negative dt", lambda: simulator(dt=-1e-10), ValueError, r"dt must be a positive time step in s, got -1e-10"),
    case("zero dt", lambda: simulator(dt=0.0), ValueError, r"dt must be a positive time step in s, got 0.0"),
    case("NaN dt", lambda: simulator(dt=math.nan), ValueError, r"dt must be a positive time step in s, got nan"),
    case("dt above the estimate", lambda: simulator(dt=1e-6), ValueError,
         r"dt = 1.000e-06 s exceeds the critical time step estimate .* \(set by (lower|upper) block"),
    case("zero dt_safety (simulator)", lambda: simulator(dt_safety=0.0), ValueError, r"dt_safety must be in \(0, 1\]"),
    case("dt_safety 1.5 (simulator)", lambda: simulator(dt_safety=1.5), ValueError, r"dt_safety must be in \(0, 1\]"),
    case("zero check interval (simulator)", lambda: simulator(check_interval=0), ValueError,
         r"check_interval must be an integer >= 1, got 0"),
    # -- inconsistent geometry ------------------------------------------------------------------------
    case("teeth taller than the layer", lambda: build_scene(ShearScene, "small", tooth_height=0.5e-3), ValueError,
         r"tooth_height must be in \[0, 0.0002\) m for layer_thickness = 0.0003 m"),
    case("teeth just too tall (sample)", lambda: shear_sample(**(SMALL_SHEAR | dict(tooth_height=0.2e-3))), ValueError,
         r"tooth_height must be in \[0, 0.0002\) m .*lower tooth_height or raise layer_thickness"),
    case("box smaller than the grains", lambda: build_scene(OedometerScene, "small", box_size=10e-6), ValueError,
         r"grain_diameter must be in \(0, 5e-06\] m .*box_size = 1e-05 m"),
    case("subgrain larger than the disc", lambda: brazilian_sample(disc_diameter=10e-6, subgrain_size=20e-6),
         ValueError, r"subgrain_size must be in \[2.5e-08, 1e-05\], got 2e-05"),
    case("teeth not fitting the period",
         lambda: build_scene(ShearScene, "small", tooth_spacing=0.3e-3, tooth_base_width=0.2e-3,
                             tooth_tip_width=0.05e-3),
         ValueError, r"period_length \(0.001 m\) must be a positive integer multiple of tooth_spacing"),
    case("period too short for the grains",
         lambda: build_scene(ShearScene, "small", period_length=0.2e-3, tooth_spacing=0.2e-3,
                             tooth_base_width=0.1e-3, tooth_tip_width=0.05e-3),
         ValueError, r"period_length must be in \[.*, 10\] m \(at least twice the largest grain extent"),
]


@pytest.mark.parametrize("call, error, pattern", CASES)
def test_bad_input(call, error, pattern):
    with pytest.raises(error, match=pattern):
        call()


# -- config files ---------------------------------------------------------------------------------------
FILE_CASES = [
    pytest.param("nope.toml", None, r"config file '.*nope.toml' does not exist", id="missing config file"),
    pytest.param("bad.toml", "k_n = = 1\n", r"config file '.*bad.toml' is not valid TOML", id="broken TOML"),
    pytest.param("bad.json", '{"k_n": }', r"config file '.*bad.json' is not valid JSON", id="broken JSON"),
    pytest.param("list.json", "[1, 2]", r"config file '.*list.json' must hold a table of name = value pairs",
                 id="JSON list"),
]


@pytest.mark.parametrize("name, text, pattern", FILE_CASES)
def test_bad_input_config_file(tmp_path, name, text, pattern):
    if text is not None:
        (tmp_path / name).write_text(text)
    with pytest.raises(ValueError, match=pattern):
        read_config_file(tmp_path / name)


def test_bad_input_typo_in_a_config_file_is_named(tmp_path):
    p = tmp_path / "study.toml"
    p.write_text("[parameters]\nk_n = 4.2e15\nsubgrian_size = 1e-5\n")
    with pytest.raises(ValueError, match=r"unknown parameter 'subgrian_size'; did you mean subgrain_size"):
        BrazilianScene.configure(None, read_config_file(p), None)


def test_bad_input_builder_names_the_body_and_keeps_the_others():
    b = ModelBuilder()
    for k in range(5):
        b.add_body(rect(2 * k * A, 0, A, A), name=f"subgrain {k}")
    with pytest.raises(GeometryError, match=r"^subgrain 5: polygon is not simple"):
        b.add_body(np.array(BOWTIE) + [20 * A, 0], name="subgrain 5")
    assert [s.name for s in b.bodies] == [f"subgrain {k}" for k in range(5)]


def test_bad_input_add_bodies_and_add_bonds_add_nothing_when_one_is_bad():
    b = ModelBuilder()
    b.add_body(rect(0, 4 * A, A, A))
    v = np.stack([rect(2 * k * A, 0, A, A) for k in range(3)])
    v[2] = v[2][::-1]
    with pytest.raises(GeometryError, match=r"^body 3: vertices are clockwise"):
        b.add_bodies(v)
    assert len(b.bodies) == 1
    b.add_bodies(v[:2])
    with pytest.raises(ValueError, match=r"bond pair \(1, 5\)"):
        b.add_bonds([(0, 1), (1, 5)])
    assert b.bond_pairs == []


# -- the command line -------------------------------------------------------------------------------------
CLI_CASES = [
    pytest.param(["run", "brazilian", "--set", "k_n=-1"], r"k_n = '-1' is out of range: allowed \(0, inf\) Pa/m",
                 id="negative stiffness"),
    pytest.param(["run", "brazilian", "--set", "k_nn=1"], r"unknown parameter 'k_nn'; did you mean k_n", id="typo"),
    pytest.param(["run", "brazilian", "--set", "seeds=0..19"],
                 r"unknown parameter 'seeds'; a cohort of sample seeds is `gouge-warp run SCENE --seeds 0..19`",
                 id="a cohort asked for as a parameter"),
    pytest.param(["run", "brazilian", "--set", "dt_safety=2"], r"dt_safety = '2' is out of range: allowed \(0, 1\]",
                 id="dt_safety above 1"),
    pytest.param(["run", "oedometer", "--set", "density=0"],
                 r"density = '0' is out of range: allowed \(0, inf\) kg/m\^3", id="zero density"),
    pytest.param(["run", "shear", "--set", "mu_p=-0.2"], r"mu_p = '-0.2' is out of range: allowed \[0, 10\]",
                 id="negative friction"),
    pytest.param(["run", "brazilian", "--set", "k_t=abc"], r"k_t must be a number", id="stiffness not a number"),
    pytest.param(["run", "brazilian", "--set", "k_bond=none"], r"k_bond must be given", id="C_bond without k_bond"),
    pytest.param(["run", "brazilian", "--set", "k_n"], r"--set expects name=value, got 'k_n'", id="--set without ="),
    pytest.param(["run", "brazilian", "--config", "{tmp}/nope.toml"], r"config file '.*nope.toml' does not exist",
                 id="missing config file"),
    pytest.param(["run", "brazilian", "--config", "{tmp}/bad.toml"], r"config file '.*bad.toml' is not valid TOML",
                 id="broken config file"),
    pytest.param(["run", "triaxial"], r"unknown scene 'triaxial' \(choose from brazilian, oedometer, shear\)",
                 id="unknown scene"),
    pytest.param(["run", "brazilian", "--preset", "huge"], r"unknown preset 'huge'", id="unknown preset"),
    pytest.param(["run", "brazilian", "--device", "tpu"], r"device must be 'cpu', 'cuda', 'cuda:N' or 'auto'",
                 id="unknown device"),
    pytest.param(["run", "oedometer", "--preset", "small", "--set", "box_size=10e-6", "--device", "cpu"],
                 r"grain_diameter must be in \(0, 5e-06\] m .*box_size = 1e-05 m", id="box smaller than the grains"),
    pytest.param(["run", "shear", "--preset", "small", "--set", "tooth_height=0.5e-3", "--device", "cpu"],
                 r"tooth_height must be in \[0, 0.0002\) m", id="teeth taller than the layer"),
]


@pytest.mark.parametrize("argv, pattern", CLI_CASES)
def test_bad_input_cli(tmp_path, capsys, argv, pattern):
    (tmp_path / "bad.toml").write_text("k_n = = 1\n")
    out = tmp_path / "run"
    argv = [a.replace("{tmp}", str(tmp_path)) for a in argv] + ["--out", str(out), "--quiet"]
    assert cli.main(argv) == 2
    last = capsys.readouterr().err.strip().splitlines()[-1]
    assert last.startswith("gouge-warp: error: ")
    assert re.search(pattern, last), last
    assert not out.exists()  # a failure before the first step leaves nothing


def test_bad_input_cli_run_without_out(capsys):
    assert cli.main(["run", "brazilian"]) == 2
    assert "gouge-warp: error: --out DIR is required" in capsys.readouterr().err


def test_bad_input_cli_resume_of_a_folder_that_is_no_run(tmp_path, capsys):
    assert cli.main(["resume", str(tmp_path / "nothing")]) == 2
    assert re.search(r"gouge-warp: error: .*nothing is not a run folder", capsys.readouterr().err)


def test_resume_help_names_every_parameter_resume_may_change_and_refuses_the_rest(tmp_path, capsys):
    """The help of `resume --set` lists what RESUME_OVERRIDES allows (it named two of the four), and
    a physics parameter (the contact stiffness) is refused by name."""
    from gouge_warp.scenarios.runner import RESUME_OVERRIDES, resume_run

    sub = next(a for a in cli.build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    text = sub.choices["resume"].format_help()
    assert all(name in text for name in RESUME_OVERRIDES), text
    run = tmp_path / "run"
    run.mkdir()
    (run / "config.json").write_text('{"scene": "oedometer"}')
    (run / "checkpoints").mkdir()
    with pytest.raises(ValueError, match="resume can change only .*; not k_n"):
        with pytest.MonkeyPatch.context() as mp:
            mp.setattr("gouge_warp.io.checkpoint.latest_checkpoint", lambda d: run / "checkpoints" / "ckpt.h5")
            resume_run(run, progress=False, overrides={"k_n": 4e15})


def test_bad_input_matrix_is_large():
    assert len(CASES) + len(FILE_CASES) + len(CLI_CASES) >= 20
