"""``python -m flexspace_rs``: the ``flexspace`` command."""

from .cli import main

raise SystemExit(main())
