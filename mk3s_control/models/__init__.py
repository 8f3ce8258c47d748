"""Models of the arm and its servos: kinematics, joint servos, compensators, symbolic work.

What the chapter's method is built on, with no planning in it:
:mod:`~mk3s_control.models.kinematics` (eq. 1, 2, the Jacobian derived with
sympy), :mod:`~mk3s_control.models.servo` (the joint servo of eq. 3, 4 as
python-control transfer functions, nonlinear and sampled systems),
:mod:`~mk3s_control.models.joint_model` (the same servo as a fast discrete
model), :mod:`~mk3s_control.models.compensator` (Goto's eq. 16 and the other
compensators), :mod:`~mk3s_control.models.symbolic` (the sympy derivations,
run on first use and cached), :mod:`~mk3s_control.models.frequency`
(frequency-domain measures) and :mod:`~mk3s_control.models.real_servo`
(eq. 4 plus the effects a real arm has: delay, lag, friction, encoder).

Layer 2.  May import the base modules of :mod:`mk3s_control` and
:mod:`mk3s_control.io`; nothing above.
"""
