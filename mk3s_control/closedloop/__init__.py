"""The closed loop: taught data through the saturating servos, its metrics and promises.

The pipeline's second half and the experiment that runs the whole of it:
:mod:`~mk3s_control.closedloop.simulate` (the servo engines, with the
python-control reference in :mod:`~mk3s_control.closedloop.reference`),
:mod:`~mk3s_control.closedloop.loop` (plan -> compensator -> servos -> end
effector), :mod:`~mk3s_control.closedloop.headroom` (plans checked and
re-planned by simulation), :mod:`~mk3s_control.closedloop.gain_box` and
:mod:`~mk3s_control.closedloop.robust` (one plan for a box of servo gains;
its price in :mod:`~mk3s_control.closedloop.robust_price`),
:mod:`~mk3s_control.closedloop.model_error` (compensators under model
error), :mod:`~mk3s_control.closedloop.poles` (pole analysis for notebook
02), :mod:`~mk3s_control.closedloop.metrics`,
:mod:`~mk3s_control.closedloop.promises` (the chapter's constraints checked
on a run), :mod:`~mk3s_control.closedloop.limits` (bounded work) and
:mod:`~mk3s_control.closedloop.experiment` (path -> plan -> compensate ->
simulate -> metrics for one configuration).

Layer 6.  May import the base modules, :mod:`mk3s_control.io`,
:mod:`mk3s_control.models`, :mod:`mk3s_control.planner`,
:mod:`mk3s_control.optimal` and :mod:`mk3s_control.config`.
"""
