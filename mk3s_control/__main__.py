"""Allow ``python -m mk3s_control``: the ``mk3s-control`` script's launcher, signals included.

The launcher (:mod:`mk3s_control_launch`) installs the one-line signal
handlers before the package imports and keeps them after
:func:`mk3s_control.cli.app.main` returns, so a SIGINT or SIGTERM in the
interpreter's last moments is one line and 130 / 143 too, never the
default death by the signal.
"""

import sys

try:
    from mk3s_control_launch import main
except ImportError:  # pragma: no cover - the package imported from a source tree without it
    from mk3s_control.cli.app import main

sys.exit(main())
