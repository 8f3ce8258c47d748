"""The real arm: identification from run logs, iterative learning, learning trials.

:mod:`~mk3s_control.realarm.identify` fits the servos of eq. (4) to a run
log (with :mod:`~mk3s_control.realarm.lsq_stats` for the intervals),
:mod:`~mk3s_control.realarm.learning` improves taught data from run to run
within the acceleration margin of :mod:`~mk3s_control.realarm.demand_limit`,
:mod:`~mk3s_control.realarm.trials` runs learning trials and
:mod:`~mk3s_control.realarm.trial_metrics` measures them.
:mod:`~mk3s_control.realarm.servo_fit` holds identify's result,
:mod:`~mk3s_control.realarm.capability` measures the acceleration each
joint actually has (per direction, along the path) and builds a limit
probe.  Test arms (``arm(t, u) -> RunLog``):
:mod:`~mk3s_control.realarm.servo_arms` (eq. 4 with the effects of
``[real_servo]`` and an encoder offset, and held-out random arms) and
:mod:`~mk3s_control.realarm.rigid_arm` (the MK-3s as a coupled rigid body
in pinocchio, the ``rigid`` extra).

Layer 7.  May import everything below it: the base modules,
:mod:`mk3s_control.io`, :mod:`mk3s_control.models`,
:mod:`mk3s_control.planner`, :mod:`mk3s_control.optimal`,
:mod:`mk3s_control.config` and :mod:`mk3s_control.closedloop`.
"""
