"""`python -m dog_core ...`: the command line."""

from dog_core.cli import main

raise SystemExit(main())
