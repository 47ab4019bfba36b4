"""`gouge-warp merge`: one cohort table from sweeps run apart (scenarios/sweep_merge.py).

The tables are written here the way a sweep writes its summary.csv (csv.DictWriter, Python's
own number formatting), with strengths drawn from a known size law, so the fit of the merged
table can be checked against the fit of all rows at once; nothing is stepped."""

import csv
import json

import h5py
import numpy as np
import pytest

from gouge_warp.analysis import weibull_size_fit
from gouge_warp.cli import main
from gouge_warp.scenarios.sweep_merge import MERGE_RECORD, merge

D = 200e-6
STUDY = """scene = "brazilian"
title = "size cohort"
plot = { x = "size_ratio", y = ["diametral_strength_pa"] }
[vary]
subgrain_size = [20e-6, 5e-6]
seed = [0, 1]
"""


def write_table(path, sizes, seeds, status=None, rng=None):
    """A sweep's summary.csv of cases (size, seed): strength 300 MPa (D/d)^-0.2 times a
    lognormal scatter."""
    rng = rng or np.random.default_rng(0)
    rows = []
    for d in sizes:
        for seed in seeds:
            ratio = D / d
            strength = 300e6 * ratio ** -0.2 * float(np.exp(0.08 * rng.standard_normal()))
            rows.append(dict(case=f"case_subgrain_size={d:g}_seed={seed}", subgrain_size=d, seed=seed,
                             status=(status or {}).get((d, seed), "ok"), diametral_strength_pa=strength,
                             failed=True, size_ratio=ratio, young_modulus_pa=2.0 * d * 4.2e15, end_reason=None))
    path.mkdir(parents=True, exist_ok=True)
    with open(path / "summary.csv", "w", newline="") as f:
        w = csv.DictWriter(f, list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    return rows


@pytest.fixture
def study(tmp_path):
    p = tmp_path / "study.toml"
    p.write_text(STUDY)
    return p


def test_one_table_merged_alone_is_the_same_file(tmp_path, study):
    write_table(tmp_path / "a", [20e-6, 5e-6], [0, 1, 2])
    merge(study, [tmp_path / "a"], tmp_path / "m")
    assert (tmp_path / "m" / "summary.csv").read_bytes() == (tmp_path / "a" / "summary.csv").read_bytes()


def test_later_seeds_merged_give_the_fit_of_every_row(tmp_path, study):
    rng = np.random.default_rng(3)
    first = write_table(tmp_path / "first", [20e-6, 10e-6, 5e-6], [0, 1, 2], rng=rng)
    later = write_table(tmp_path / "later", [20e-6, 10e-6, 5e-6], [3, 4, 5, 6], rng=rng)
    fine = write_table(tmp_path / "fine", [3e-6], [0, 1, 2, 3], status={(3e-6, 2): "failed"}, rng=rng)
    assert main(["merge", str(study), str(tmp_path / "first"), str(tmp_path / "later"),
                 str(tmp_path / "fine" / "summary.csv"), "--out", str(tmp_path / "all")]) == 0
    every = first + later + fine
    with open(tmp_path / "all" / "summary.csv", newline="") as f:
        merged = list(csv.DictReader(f))
    assert [r["case"] for r in merged] == [r["case"] for r in every]
    assert [float(r["diametral_strength_pa"]) for r in merged] == [r["diametral_strength_pa"] for r in every]
    ok = [r for r in every if r["status"] == "ok"]
    fit = weibull_size_fit(np.array([r["size_ratio"] for r in ok]), np.array([r["diametral_strength_pa"] for r in ok]))
    cohort = json.loads((tmp_path / "all" / "cohort.json").read_text())
    assert cohort["weibull"]["weibull_modulus"] == pytest.approx(fit["weibull_modulus"], rel=1e-12)
    assert 6 < cohort["weibull"]["weibull_modulus"] < 20  # (the law's m = 10, seven seeds a size)
    by = {round(s["size_ratio"], 6): s for s in cohort["by_size"]}
    assert by[10.0]["n"] == 7 and by[round(D / 3e-6, 6)]["n"] == 3  # (the failed disc is left out)
    coarse = [r["diametral_strength_pa"] for r in ok if r["subgrain_size"] == 20e-6]
    assert by[10.0]["mean_pa"] == pytest.approx(np.mean(coarse), rel=1e-12)
    assert by[10.0]["mean_young_modulus_pa"] == pytest.approx(2.0 * 20e-6 * 4.2e15)
    assert (tmp_path / "all" / "study.png").stat().st_size > 0
    with h5py.File(tmp_path / "all" / "summary.h5", "r") as f:
        assert len(f["diametral_strength_pa"]) == len(every) and f["seed"][-1] == 3
    record = json.loads((tmp_path / "all" / MERGE_RECORD).read_text())
    assert [s["rows"] for s in record["sources"]] == [9, 12, 4] and record["finished"] == 24


def test_a_realisation_in_two_sources_is_refused_and_nothing_is_written(tmp_path, study, capsys):
    write_table(tmp_path / "a", [20e-6], [0, 1, 2])
    write_table(tmp_path / "b", [20e-6], [2, 3])
    assert main(["merge", str(study), str(tmp_path / "a"), str(tmp_path / "b"), "--out", str(tmp_path / "m")]) == 2
    err = capsys.readouterr().err
    assert "the case subgrain_size = 2e-05, seed = 2 is in" in err and "counted twice" in err
    assert not (tmp_path / "m").exists()


def test_a_table_without_a_varied_parameter_is_refused(tmp_path, study):
    write_table(tmp_path / "a", [20e-6], [0])
    rows = list(csv.DictReader(open(tmp_path / "a" / "summary.csv")))
    with open(tmp_path / "b.csv", "w", newline="") as f:
        w = csv.DictWriter(f, [k for k in rows[0] if k != "seed"])
        w.writeheader()
        w.writerows([{k: v for k, v in r.items() if k != "seed"} for r in rows])
    with pytest.raises(ValueError, match=r"b.csv'.*no column 'seed', one of the study's varied parameters"):
        merge(study, [tmp_path / "a", tmp_path / "b.csv"], tmp_path / "m")
    with pytest.raises(ValueError, match="no summary.csv"):
        merge(study, [tmp_path / "missing"], tmp_path / "m")


def test_the_merged_table_may_replace_one_of_its_sources(tmp_path, study):
    """A cohort folder grown in place: its own table and the new seeds' into the same folder."""
    first = write_table(tmp_path / "cohort", [20e-6], [0, 1])
    later = write_table(tmp_path / "more", [20e-6], [2, 3], rng=np.random.default_rng(9))
    merge(study, [tmp_path / "cohort", tmp_path / "more"], tmp_path / "cohort")
    with open(tmp_path / "cohort" / "summary.csv", newline="") as f:
        assert [int(r["seed"]) for r in csv.DictReader(f)] == [r["seed"] for r in first + later]
    # grown again: the record of the first merge stays inside the second's
    write_table(tmp_path / "most", [20e-6], [4], rng=np.random.default_rng(10))
    merge(study, [tmp_path / "cohort", tmp_path / "most" / "summary.csv"], tmp_path / "cohort")
    record = json.loads((tmp_path / "cohort" / MERGE_RECORD).read_text())
    assert [s["rows"] for s in record["sources"]] == [4, 1] and record["rows"] == 5
    assert "merged_from" not in record["sources"][1]
    inner = record["sources"][0]["merged_from"]
    assert [(s["source"], s["rows"]) for s in inner["sources"]] == [(str(tmp_path / "cohort"), 2),
                                                                     (str(tmp_path / "more"), 2)]
    assert "merged_from" not in inner["sources"][0]  # (the first merge's sources were plain sweeps)


def test_the_summary_table_keeps_every_column_or_refuses(tmp_path):
    from gouge_warp.scenarios.sweep import write_table_csv

    rows = [dict(case="a", seed=0, value=1.5), dict(case="b", seed=1, value=None)]
    write_table_csv(tmp_path / "t.csv", rows, ["case", "seed", "value"])
    assert (tmp_path / "t.csv").read_text().splitlines() == ["case,seed,value", "a,0,1.5", "b,1,"]
    with pytest.raises(ValueError, match="not in the table: \\['value'\\]"):
        write_table_csv(tmp_path / "t.csv", rows, ["case", "seed"])
    assert (tmp_path / "t.csv").read_text().splitlines()[1] == "a,0,1.5"  # the old table stays


def test_an_oedometer_ensemble_of_seeds_alone_gets_its_figures(tmp_path):
    """`run oedometer --seeds 0..7` varies the seed alone: its figures must put the members
    against their seed (the H100's eight-member reference ensemble of 2026-12-25 finished every
    member and then stopped on a StopIteration here, looking for a varied value besides the seed)."""
    from gouge_warp.scenarios.study_plots import plot_oedometer_study

    rows = []
    for seed, h0 in ((0, 80e-6), (1, 75e-6)):
        case = f"case_00{seed}_seed={seed}"
        (tmp_path / case).mkdir()
        h = np.linspace(h0, 0.9 * h0, 501)  # strain steps of 2e-4
        stress = 1e9 * (h0 - h) / h0  # 1 GPa times the strain
        lines = ["wall_height,vertical_stress,damage"] + [f"{a:.17g},{b:.17g},0.0" for a, b in zip(h, stress)]
        (tmp_path / case / "series.csv").write_text("\n".join(lines) + "\n")
        rows.append({"case": case, "seed": seed, "zero_load_height_m": h0})
    study = {"scene": "oedometer", "vary": {"seed": [0, 1]}}
    plot_oedometer_study(study, rows, tmp_path)
    table = (tmp_path / "study_strains.csv").read_text().splitlines()
    assert table[0].split(",")[:3] == ["case", "seed", "stress_at_0.02_pa"]
    # each member's stress at 2 % strain, read from its own zero-load height (the other's would
    # put the 75 um member 6 % off; the first record at or past 2 % may be one step of 2e-4 past it)
    assert [float(line.split(",")[2]) for line in table[1:]] == pytest.approx([2e7, 2e7], rel=0.02)
    assert (tmp_path / "study_curves.png").stat().st_size > 0
