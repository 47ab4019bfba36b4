"""`python -m gouge_warp ...` is the `gouge-warp` command (where no console script is installed)."""

from gouge_warp.cli import main

raise SystemExit(main())
