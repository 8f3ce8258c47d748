"""Interactive pole analysis: sliders for mu1 = mu2, gamma, Kp and Kv (notebook 02).

:func:`~mk3s_control.closedloop.poles.analyse_poles` computes, for one
setting, everything the sliders show. :class:`PoleExplorer` holds a figure
and redraws it for a new setting (:meth:`PoleExplorer.update`, the sliders'
callback, which a test drives without a browser);
:meth:`PoleExplorer.widgets` wires it to ipywidgets sliders (extra
``notebooks``).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from mk3s_control.closedloop.poles import PoleAnalysis, analyse_poles
from mk3s_control.exceptions import ParameterError

if TYPE_CHECKING:
    import ipywidgets
    from matplotlib.figure import Figure

    from mk3s_control.config import Config

__all__ = ["PoleExplorer"]

#: Slider ranges (min, max, step): mu1 = mu2 and gamma [rad/s], Kp and Kv [1/s].
SLIDER_RANGES = {
    "mu": (-240.0, -10.0, 5.0),
    "gamma": (-800.0, -20.0, 10.0),
    "kp": (2.0, 60.0, 0.5),
    "kv": (2.0, 60.0, 0.5),
}


class PoleExplorer:
    """A figure that follows sliders for ``mu1 = mu2``, ``gamma``, ``Kp`` and ``Kv``.

    Parameters
    ----------
    config : Config, optional
        The base configuration; default the chapter's experiment with the Goto compensator.  Its
        regulator poles must be real.
    run : bool, keyword-only, default True
        Run the closed loop on every update (about a second).

    Attributes
    ----------
    figure : matplotlib.figure.Figure
        Redrawn by :meth:`update`.
    analysis : PoleAnalysis
        The last setting's analysis.
    updates : int
        How many settings were analysed.

    Raises
    ------
    ParameterError
        If the base configuration's regulator poles are complex.

    Examples
    --------
    In a notebook: ``PoleExplorer().widgets()`` shows the sliders and the
    figure; from Python, ``PoleExplorer().update(mu=-120)`` redraws it.
    """

    def __init__(self, config: Config | None = None, *, run: bool = True) -> None:
        from matplotlib.figure import Figure

        from mk3s_control.config import default_config

        self.config = default_config().replace(kind="goto") if config is None else config
        poles = self.config.poles
        if isinstance(poles.mu1, complex) or isinstance(poles.mu2, complex):
            raise ParameterError("the sliders need real regulator poles (mu1 = mu2)")
        self.run: bool = bool(run)
        self.values: dict[str, float] = {
            "mu": float(poles.mu1),
            "gamma": float(poles.gamma),
            "kp": float(self.config.servo.position_gain[0]),
            "kv": float(self.config.servo.velocity_gain[0]),
        }
        self.figure: Figure = Figure(figsize=(11.69, 6.5), layout="constrained")
        self.analysis: PoleAnalysis | None = None
        self.updates: int = 0
        self._output: Any = None  # the ipywidgets.Output, made by widgets()

    def update(self, **values: float) -> PoleAnalysis:
        """Analyse a new setting and redraw the figure (the sliders' callback).

        Parameters
        ----------
        **values : float
            Any of ``mu``, ``gamma`` [rad/s], ``kp``, ``kv`` [1/s]; the
            others keep their last values.

        Returns
        -------
        PoleAnalysis
            The new analysis (also :attr:`analysis`).

        Raises
        ------
        ParameterError
            For an unknown name or an invalid value.
        """
        from mk3s_control.reporting.joint_plots import plot_pole_analysis

        unknown = sorted(set(values) - set(self.values))
        if unknown:
            raise ParameterError(f"unknown slider {unknown[0]!r} (sliders: mu, gamma, kp, kv)")
        self.values.update({k: float(v) for k, v in values.items()})
        self.analysis = analyse_poles(**self.values, config=self.config, run=self.run)
        self.updates += 1
        plot_pole_analysis(self.analysis, self.figure)
        self._show()
        return self.analysis

    def _show(self):
        if self._output is None:
            return
        from IPython.display import display

        self._output.clear_output(wait=True)
        with self._output:
            display(self.figure)

    def widgets(self) -> ipywidgets.VBox:
        """Return ipywidgets sliders for mu1 = mu2, gamma, Kp, Kv above the figure.

        Returns
        -------
        ipywidgets.VBox
            Four ``FloatSlider`` (``continuous_update=False``: one closed-loop
            run per release) and an ``Output`` showing the figure; moving
            a slider calls :meth:`update`.

        Raises
        ------
        MissingDependencyError
            Without ipywidgets (``pip install -e '.[notebooks]'``).
        """
        try:
            import ipywidgets as ipw
        except ImportError:
            from mk3s_control.exceptions import MissingDependencyError

            raise MissingDependencyError(
                "the sliders need ipywidgets: pip install -e '.[notebooks]'"
            ) from None
        labels = {
            "mu": "mu1 = mu2 [rad/s]",
            "gamma": "gamma [rad/s]",
            "kp": "Kp [1/s]",
            "kv": "Kv [1/s]",
        }
        sliders = {}
        for name, (lo, hi, step) in SLIDER_RANGES.items():
            value = min(max(self.values[name], lo), hi)
            sliders[name] = ipw.FloatSlider(
                value=value,
                min=lo,
                max=hi,
                step=step,
                description=labels[name],
                continuous_update=False,
                style={"description_width": "initial"},
                layout=ipw.Layout(width="45%"),
            )
        self.sliders = sliders
        self._output = ipw.Output()

        def on_change(change, name):
            self.update(**{name: change["new"]})

        for name, slider in sliders.items():
            slider.observe(lambda change, name=name: on_change(change, name), names="value")
        self.update(**{k: s.value for k, s in sliders.items()})
        rows = [
            ipw.HBox([sliders["mu"], sliders["gamma"]]),
            ipw.HBox([sliders["kp"], sliders["kv"]]),
        ]
        return ipw.VBox([*rows, self._output])
