"""`python -m gouge_warp ...` is the `gouge-warp` command (where no console script is installed)."""

from gouge_warp.cli import main

if __name__ == "__main__":  # (not when a spawned worker process imports it)
    raise SystemExit(main())
