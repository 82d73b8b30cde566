"""``python -m kickopt``."""

from ._cli import main

raise SystemExit(main())
