"""Command line interface ``mk3s-control``.

Errors on bad input are one line on stderr and exit status 2, never a
traceback.
"""

from __future__ import annotations

import argparse
import sys

from .exceptions import Mk3sError

__all__ = ["main"]


def _cmd_models(args) -> int:
    import numpy as np

    from .analysis import flat_bandwidth
    from .compensator import goto_coefficients, residual_lag, tracking_tf
    from .servo import servo_tf

    kp, kv, mu1, mu2, gamma = args.kp, args.kv, args.mu1, args.mu2, args.gamma
    c = goto_coefficients(kp, kv, mu1, mu2, gamma)
    g = servo_tf(kp, kv)
    t = tracking_tf(kp, kv, mu1, mu2, gamma)
    zeta = np.sqrt(kv / kp) / 2
    lag = residual_lag(kp, kv, mu1, mu2, gamma)
    lines = [
        f"Joint servo, eq. (4):  G(s) = {kp * kv:g} / (s^2 + {kv:g} s + {kp * kv:g})",
        f"  natural frequency {np.sqrt(kp * kv):.4g} rad/s, damping ratio {zeta:.4g}, "
        f"low-frequency lag 1/Kp = {1e3 / kp:.4g} ms",
        f"Goto compensator, eq. (16), mu1 = {mu1:g}, mu2 = {mu2:g}, gamma = {gamma:g} rad/s:",
        f"  a3 = {c.a3:.6g}   a2 = {c.a2:.6g}   a1 = {c.a1:.6g}   a0 = {c.a0:.6g}",
        "  F(0) = +1 (the chapter's leading minus is a misprint, see mk3s_control.symbolic)",
        f"Tracking system T = G F = ({c.P:.6g} s + {c.Q:.6g}) / ((s - mu1)(s - mu2)(s - gamma))",
        f"  zero at {-c.Q / c.P:.4g} rad/s, residual lag {1e3 * lag:.4g} ms, "
        f"|T(jw)| within 1 % of 1 up to {flat_bandwidth(t):.4g} rad/s "
        f"(servo alone: {flat_bandwidth(g):.4g} rad/s)",
    ]
    print("\n".join(lines))
    return 0


class _OneLineParser(argparse.ArgumentParser):
    """ArgumentParser whose usage errors are one line on stderr, exit status 2."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message} (see --help)\n")


def _parser() -> argparse.ArgumentParser:
    parser = _OneLineParser(
        prog="mk3s-control",
        description="Trajectory planning and Goto delay compensation for the Performer MK-3s.",
    )
    sub = parser.add_subparsers(dest="command", required=True)
    models = sub.add_parser("models", help="print the servo, compensator and tracking models")
    models.add_argument("--kp", type=float, default=15.0, help="position gain Kp [1/s] (15)")
    models.add_argument("--kv", type=float, default=15.0, help="velocity gain Kv [1/s] (15)")
    models.add_argument("--mu1", type=float, default=-60.0, help="regulator pole [rad/s] (-60)")
    models.add_argument("--mu2", type=float, default=-60.0, help="regulator pole [rad/s] (-60)")
    models.add_argument("--gamma", type=float, default=-200.0, help="observer pole [rad/s] (-200)")
    models.set_defaults(func=_cmd_models)
    return parser


def main(argv=None) -> int:
    """Run the command line interface.

    Parameters
    ----------
    argv : list of str, optional
        Arguments without the program name; ``sys.argv[1:]`` by default.

    Returns
    -------
    int
        Exit status: 0 on success, 2 on bad input.
    """
    parser = _parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except Mk3sError as exc:
        print(f"mk3s-control: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
