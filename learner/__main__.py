"""``python -m learner``: the ``mpo`` command."""

from learner.app.cli.main import main

raise SystemExit(main())
