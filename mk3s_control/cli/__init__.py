"""The command line ``mk3s-control``: one module per group of subcommands.

:mod:`~mk3s_control.cli.app` parses the command line and runs ``config``,
``plan``, ``simulate``, ``report``, ``export`` and ``sweep``;
:mod:`~mk3s_control.cli.identify` and :mod:`~mk3s_control.cli.learn` run
``identify`` and ``learn``; :mod:`~mk3s_control.cli.console` holds the
runtime (one-line signals and logging to stderr).  Internal: the API is
:mod:`mk3s_control` and its subpackages.

Layer 11.  The top but for the package namespace itself.  May import every
other layer, but not the namespace :mod:`mk3s_control` itself.
"""
