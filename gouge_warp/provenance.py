"""Which code made a result: the git commit of the running tree, for run folders and records."""

from __future__ import annotations

import functools
import os
import subprocess
from pathlib import Path


@functools.cache
def code_commit() -> str | None:
    """Short commit of the code that runs, with "-dirty" when tracked files differ from it; None
    outside a git checkout. GOUGE_WARP_COMMIT names it where the tree travels without its .git
    (a copy on a GPU machine). Read once per process: a long-lived process (a sweep's worker)
    keeps running the code it imported while the checkout moves on, and its later runs must not
    name a newer commit (the first read comes with the process's first run, seconds after its
    imports)."""
    if os.environ.get("GOUGE_WARP_COMMIT"):
        return os.environ["GOUGE_WARP_COMMIT"]
    here = Path(__file__).resolve().parent

    def git(*args: str) -> str:
        return subprocess.run(["git", *args], cwd=here, capture_output=True, text=True, timeout=5,
                              check=True).stdout.strip()

    try:
        sha = git("rev-parse", "--short", "HEAD")
        dirty = git("status", "--porcelain", "--untracked-files=no")
    except Exception:  # noqa: BLE001 - no git, or not a checkout
        return None
    return (sha + ("-dirty" if dirty else "")) or None
