"""The command line ``mk3s-control``: one module per subcommand.

:mod:`~mk3s_control.cli.app` parses the command line and runs the
subcommands: ``models``, ``config``, ``plan`` and ``simulate``
(:mod:`~mk3s_control.cli.run`), ``report`` (:mod:`~mk3s_control.cli.report`),
``export`` (:mod:`~mk3s_control.cli.export`), ``sweep``
(:mod:`~mk3s_control.cli.sweep`), ``identify`` (:mod:`~mk3s_control.cli.identify`)
and ``learn`` (:mod:`~mk3s_control.cli.learn`), with the helpers they share in
:mod:`~mk3s_control.cli.common` and the runtime (one-line signals, logging
to stderr) in :mod:`~mk3s_control.cli.console`.  Internal: the API is
:mod:`mk3s_control` and its subpackages.

Layer 11.  The top but for the package namespace itself.  May import every
other layer, but not the namespace :mod:`mk3s_control` itself.
"""
