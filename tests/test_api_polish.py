"""Small things noticed beside the layers (issue 18 item 5): names, reprs, flags."""

import logging

import pytest

import mk3s_control as mk
from mk3s_control.cli.app import main
from mk3s_control.closedloop.experiment import plan_experiment
from mk3s_control.models.joint_model import model_tf


@pytest.mark.parametrize("delay", [0, 2])
def test_the_joint_model_has_a_name_for_legends(delay):
    g = model_tf(15.0, 15.0, 1e-3, lag=0.002, delay=delay)
    assert g.name == "joint_model"  # not python-control's "sys[k]" or "sys[k]$sampled"


def test_a_constraint_report_reads_in_one_short_line():
    report = plan_experiment(mk.default_config(), "proposed").constraints
    text = repr(report)
    assert "\n" not in text and len(text) < 300
    assert text.startswith("ConstraintReport(ok=True") and "intervals>" in text


def test_quiet_and_verbose_also_go_before_the_subcommand(capsys):
    assert main(["-q", "config"]) == 0
    assert capsys.readouterr().out.startswith("# mk3s_control configuration")


def _logged(argv, caplog):
    caplog.clear()
    with caplog.at_level(logging.DEBUG, logger="mk3s_control"):
        assert main(argv) == 0
    return [r for r in caplog.records if r.name.startswith("mk3s_control")]


def test_vv_says_more_than_v(tmp_path, caplog, monkeypatch):
    # setup_logging gives the package logger its own stderr handler and stops propagation;
    # caplog's handler sits on the root, so the records are let through to it here
    import mk3s_control.cli.console as console

    real = console.setup_logging

    def keep_propagating(quiet=False, verbose=0):
        restore = real(quiet, verbose)
        logging.getLogger("mk3s_control").propagate = True
        return restore

    monkeypatch.setattr("mk3s_control.cli.app.setup_logging", keep_propagating)
    argv = ["plan", "-o", str(tmp_path / "a")]
    v = [r for r in _logged(["-v", *argv], caplog) if r.levelno >= logging.DEBUG]
    vv = _logged(["-vv", *argv[:2], str(tmp_path / "b")], caplog)
    assert not any(r.levelno == logging.DEBUG for r in v)
    debug = [r.getMessage() for r in vv if r.levelno == logging.DEBUG]
    assert any(m.startswith("mk3s_control ") and "numpy" in m for m in debug)
    assert any("closed-loop check 0" in m for m in debug)
    assert any(m.startswith("plan: done in") for m in debug)
