"""Changes that should move nothing move nothing: a pinned commit and this code give
bit-identical checkpoints, run.h5 files and series on the CPU, for a bonded Brazilian disc, the
periodic shear with its stress servo through every phase and the oedometer to its final strain
(benchmarks/compare_paths.py does the runs and the comparison). It was the proof of the
architecture refactor (#13) against its last old commit 5556eb9.

Pinned to OLD_PATH, a commit with the physics of this code. A later change that moves results on
purpose (new physics) fails this test by design: then move the pin to the commit of that change
(the commit after it can name it), or retire the test, and say so in the commit.
"""

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
OLD_PATH = "2bde70f"  # concave corners' vertex candidate (#11); before it 9d4b6f9 (the inside test), bf8d8a5 (record-mean stresses, lighter servo), 7660fd1 (the wedge), 5556eb9 (pre-refactor)


def _have_commit(sha: str) -> bool:
    try:
        return subprocess.run(["git", "-C", str(ROOT), "cat-file", "-e", f"{sha}^{{commit}}"],
                              capture_output=True).returncode == 0
    except OSError:
        return False


@pytest.mark.skipif(not _have_commit(OLD_PATH), reason=f"needs the git history with commit {OLD_PATH}")
def test_old_and_new_paths_are_bit_identical(tmp_path):
    res = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "compare_paths.py"), "--old", OLD_PATH,
                          "--work", str(tmp_path), "--report", str(tmp_path / "report.json")],
                         capture_output=True, text=True, timeout=900)
    assert res.returncode in (0, 1), res.stderr[-3000:]
    report = json.loads((tmp_path / "report.json").read_text())
    assert set(report["cases"]) == {"brazilian-bonded", "shear-periodic-servo", "oedometer-small"}
    for name, case in report["cases"].items():
        assert case["identical"], f"{name}: {case['differences']}"
