"""`python -m uasnet`: the `uasnet` command."""

from uasnet.cli import main

raise SystemExit(main())
