"""`python -m mapkeeper` is the same as the `mapkeeper` console script."""

from mapkeeper.cli import main

raise SystemExit(main())
