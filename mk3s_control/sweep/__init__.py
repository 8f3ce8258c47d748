"""Parameter sweeps: grids and random samples of configurations, run in parallel, resumable.

``mk3s-control sweep SPEC.toml -o DIR`` and :func:`run_sweep` evaluate the
pipeline ``path -> plan -> compensate -> simulate -> metrics`` (one
:func:`~mk3s_control.closedloop.experiment.run_experiment`) for every setting of a
sweep specification, serially, in local processes or on a Dask cluster,
and write one CSV row per setting.

Specification (TOML)
--------------------
::

    base = "config.toml"        # or inline [base.<table>] tables; default the chapter's
    samples = 200               # random draws (needed iff a parameter is random)
    seed = 7                    # seed of the random draws (needed iff samples)

    [[parameter]]
    name = "compensator.regulator_poles"   # mu1 = mu2 [rad/s]
    values = [-30, -60, -90]

    [[parameter]]
    name = "compensator.observer_pole"     # gamma [rad/s]
    linspace = [-400, -100, 4]             # start, stop, number of values

    [[parameter]]
    name = "real_servo.position_gain"      # Kp of the servos that run [1/s]
    uniform = [0.8, 1.2]                   # low, high
    relative = true                        # multiply the base value
    # joint = 2                            # only joint 2 (1..3); default all joints

Parameters are named ``table.key`` as in the configuration: every key of the
configuration reference (``docs/configuration.md``, :data:`SWEEPABLE`) can
be swept, with every value the configuration accepts for it.  Besides,
``compensator.regulator_poles`` takes one number for ``mu1 = mu2``, and
``compensator.mu1`` / ``compensator.mu2`` set one pole each.  Each parameter
has exactly one of

* ``values = [...]`` (a grid of configuration values: numbers, strings such
  as ``"zpetc"`` or ``"auto"``, lists for per-joint keys and the poles, lists
  of points for ``path.points``);
* ``linspace = [start, stop, num]`` (``num >= 1`` evenly spaced values);
* ``uniform = [low, high]`` or ``normal = [mean, std]`` (random draws);

the last three for numeric keys only.  A value the configuration refuses
for the key is an error of the spec; a setting whose combination of values
is invalid (a corner speed above the rated speed) is an error row.

For a per-joint key (``servo.*``, ``real_servo.*``, ``robot.link_lengths``
...) without ``joint``, a number applies to all three joints, a list of 3
gives each its own (three columns), and a random parameter draws each joint
independently (three columns).  ``relative = true`` multiplies the value the
key has in the setting before the parameter is applied (for ``real_servo.*``
keys that the base leaves out, the setting's ``[servo]`` value), so the
compensator keeps the nominal model while the servos that run are off by
the drawn factor.

Combination: grids form a Cartesian product (the first parameter varies
slowest); with random parameters every grid point is combined with the same
``samples`` draws (common random numbers, so grid points are compared on
equal terms), giving ``prod(grid sizes) * samples`` settings.  Draws come
from ``numpy.random.default_rng(seed)``, parameter by parameter in spec
order, each an array of shape ``(samples, columns)``.

Output
------
``DIR/results.csv``: one row per setting in setting order, columns
``id, index[, sample], <parameters>, status, <metrics>, feasible, error,
warnings``.  Parameter columns carry the key's unit from the schema
(``..._rad_per_s``, ``..._per_s``, ``..._m``); relative ones hold the factor
(``..._rel``); one per entry of a vector (``_j1.._j3``, ``_mu1``/``_mu2``);
a list of points is JSON text.  Metric columns are those of
``mk3s-control simulate`` (units in the names, per-joint values as
``_j1.._j3``).  A setting that fails has ``status = error``, empty metrics
and its one-line message in ``error``.  ``feasible`` is ``true`` when no
joint saturates (``max_demand_over_limit`` at most 1 on every joint) and
``max_contour_error_m`` is at most that setting's ``planner.tolerance``; the
**best** settings are the feasible ones with the smallest motion time (ties:
smaller contour error).  With random draws a draw is not a choice the user can make:
:meth:`SweepResult.ranked_grid_points` ranks the grid points by their share
of feasible draws, then by their worst case, and the command line prints
that ranking (:func:`summary_lines`) instead of a best draw.
``DIR/sweep.json`` holds the spec's fingerprint;
``DIR/summary.pdf`` the plots (:mod:`mk3s_control.sweep.plots`).

Resume and atomicity: every setting has a stable id (a hash of the base
configuration and its parameter values).  Each finished row is appended to
``results.csv`` as one complete line in a single write and fsync'd; a
rerun with the same spec and DIR skips the ids already there and drops a
truncated last line left by a crash.  At the end (or on Ctrl-C) the file
is rewritten atomically in setting order, so the final file does not depend
on how the work was scheduled.  A DIR holding a different spec's results is
refused unless ``force``.  A running sweep holds ``DIR/.mk3s-sweep.lock``
(its pid inside): a second sweep into DIR is refused at once, and the lock
of a sweep that was killed is taken over.  A row that a full disk cuts short
is truncated away, so the file always ends in a whole row.  At most
:data:`~mk3s_control.closedloop.limits.DEFAULT_MAX_SETTINGS` settings
(``max_settings`` / ``--max-settings``), checked before any draw is made.

Execution: ``workers=1`` runs in this process, ``workers=N`` in ``N``
spawned processes (:class:`concurrent.futures.ProcessPoolExecutor`),
``scheduler=ADDRESS`` on a Dask distributed cluster (optional extra
``dask``).  All three call the same pure function, :func:`evaluate_setting`,
so the results are identical.  A local worker ends itself within a quarter
of a second when its parent sweep is gone (kill -9, SIGTERM, a crash).

Modules: :mod:`~mk3s_control.sweep.spec` (parameters, settings),
:mod:`~mk3s_control.sweep.parse` (reading specs),
:mod:`~mk3s_control.sweep.runner` (running), :mod:`~mk3s_control.sweep.results`
(the CSV and the table), :mod:`~mk3s_control.sweep.plots` (matplotlib).

Layer 10.  May import every layer below it (base, io, models, planner,
optimal, config, closedloop, realarm, outputs, reporting); not
:mod:`mk3s_control.cli`.
"""

from mk3s_control.sweep.parse import load_sweep_spec, sweep_spec
from mk3s_control.sweep.results import SweepResult, read_results, summary_lines
from mk3s_control.sweep.runner import SweepInterrupted, evaluate_setting, run_sweep
from mk3s_control.sweep.spec import (
    METRIC_COLUMNS,
    SWEEPABLE,
    Parameter,
    Setting,
    SweepError,
    SweepSpec,
    setting_config,
)

__all__ = [
    "METRIC_COLUMNS",
    "SWEEPABLE",
    "Parameter",
    "Setting",
    "SweepError",
    "SweepInterrupted",
    "SweepResult",
    "SweepSpec",
    "evaluate_setting",
    "load_sweep_spec",
    "read_results",
    "run_sweep",
    "setting_config",
    "summary_lines",
    "sweep_spec",
]
