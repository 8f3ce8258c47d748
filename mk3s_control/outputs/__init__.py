"""What a run writes for people and robot software: sidecars, metrics documents, exports.

:mod:`~mk3s_control.outputs.metadata` describes every file the toolbox
writes (column units, the configuration and its digest, the metrics and
models documents); :mod:`~mk3s_control.outputs.export` writes trajectories
for robot software (numpy ``.npz``, ROS ``trajectory_msgs/JointTrajectory``);
:mod:`~mk3s_control.outputs.destination` is the output rule of every command
(no input or other command's file replaced without ``--force``, ``-o -``,
special files written into).

Layer 8.  May import everything below it: the base modules,
:mod:`mk3s_control.io`, :mod:`mk3s_control.models`,
:mod:`mk3s_control.planner`, :mod:`mk3s_control.optimal`,
:mod:`mk3s_control.config`, :mod:`mk3s_control.closedloop` and
:mod:`mk3s_control.realarm`.
"""
