"""``python -m cases.server``."""

from cases.server.cli import main

raise SystemExit(main())
