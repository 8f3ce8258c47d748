"""Benchmark the end-to-end PDF report (``mk3s-control report``) and its steps.

Plain script; prints a table.  Runs :func:`mk3s_control.reporting.report.build_report`
on the chapter's configuration twice in one process, writing to a temporary
folder: the first run pays the one-off work (sympy derivations and
lambdification, matplotlib's font cache, the experiment's caches), the
second shows the steady state.  The per-step times are the intervals between
the report's own progress lines (``[k/n] ...`` on stderr), so the steps
follow whatever the report does; import time is measured separately.  The
machine is shared: compare within one run.
Run: python benchmarks/bench_report.py
"""

import contextlib
import io
import re
import tempfile
import time
from pathlib import Path

_STEP = re.compile(r"^\[(\d+)/(\d+)\] (.*)$")


class _Clock(io.TextIOBase):
    """A text stream that stamps every line written to it."""

    def __init__(self):
        self.lines = []
        self._buf = ""

    def write(self, text):
        self._buf += text
        while "\n" in self._buf:
            line, self._buf = self._buf.split("\n", 1)
            self.lines.append((time.perf_counter(), line))
        return len(text)


def run_once(build_report, out):
    clock = _Clock()
    t0 = time.perf_counter()
    with contextlib.redirect_stderr(clock):
        build_report(path=out, progress=True)
    t_end = time.perf_counter()
    steps = []
    marks = [(t, m.group(3)) for t, line in clock.lines if (m := _STEP.match(line))]
    for k, (t, what) in enumerate(marks):
        nxt = marks[k + 1][0] if k + 1 < len(marks) else t_end
        steps.append((what, nxt - t))
    return t_end - t0, steps, Path(out).read_bytes()


def main():
    t0 = time.perf_counter()
    from mk3s_control.reporting.report import build_report

    t_import = time.perf_counter() - t0
    with tempfile.TemporaryDirectory() as tmp:
        first = run_once(build_report, Path(tmp) / "first.pdf")
        second = run_once(build_report, Path(tmp) / "second.pdf")
    print("build_report on the chapter's configuration (both methods, 1 ms sampling)")
    head = f"{'step':<54} {'first run [s]':>13} {'second run [s]':>14}"
    print(head)
    print("-" * len(head))
    print(f"{'import mk3s_control.reporting.report':<54} {t_import:>13.3f} {'':>14}")
    second_steps = dict(second[1])
    for what, sec in first[1]:
        print(f"{what:<54} {sec:>13.3f} {second_steps.get(what, float('nan')):>14.3f}")
    print("-" * len(head))
    print(f"{'total build_report':<54} {first[0]:>13.3f} {second[0]:>14.3f}")
    same = "the same bytes" if first[2] == second[2] else "DIFFERENT bytes"
    print(f"PDF: {len(first[2]) / 1e3:.0f} kB, both runs wrote {same}")
    print("Each step runs until the next progress line; the last one includes writing the PDF.")


if __name__ == "__main__":
    main()
