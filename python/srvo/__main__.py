"""``python -m srvo`` behaves like the ``srvo`` command."""

from srvo.cli import main

raise SystemExit(main())
