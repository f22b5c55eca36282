"""`python -m station` runs the command-line interface."""

from station.cli import main

raise SystemExit(main())
