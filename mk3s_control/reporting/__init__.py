"""Pictures and the PDF: the chapter's figures, the report's pages, the notebook widgets.

The only layer that imports matplotlib.  :mod:`~mk3s_control.reporting.report`
builds the PDF from :mod:`~mk3s_control.reporting.pages`, the figures of
:mod:`~mk3s_control.reporting.plots`, :mod:`~mk3s_control.reporting.joint_plots`
and :mod:`~mk3s_control.reporting.learning_plots`, and the tables of
:mod:`~mk3s_control.reporting.summaries`;
:mod:`~mk3s_control.reporting.interactive` has notebook 02's sliders.

Layer 9.  May import everything below it (base, io, models, planner,
optimal, config, closedloop, realarm, outputs); not :mod:`mk3s_control.sweep`
or :mod:`mk3s_control.cli`.
"""
