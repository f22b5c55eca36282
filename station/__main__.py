"""`python -m station` runs the command-line interface, through the same entry point as the
``station`` command, so signals are handled from the first instruction."""

from station.entry import main

raise SystemExit(main())
