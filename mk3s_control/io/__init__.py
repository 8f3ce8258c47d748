"""Files the toolbox reads: run logs recorded on an arm (and, to come, toolpaths).

:mod:`~mk3s_control.io.runlog` reads and writes run logs (the taught data
sent and the joint angles measured).  The atomic file helpers every layer
uses are in the base module :mod:`mk3s_control.fileio`.

Layer 1.  May import the base modules of :mod:`mk3s_control` only.
"""
