import subprocess
import sys

import pytest

from mk3s_control.cli import main


def test_models_prints_the_chapter_compensator(capsys):
    assert main(["models"]) == 0
    out = capsys.readouterr().out
    # eq. (16) with Kp = Kv = 15, mu = -60, gamma = -200, by hand:
    # B = (15 - 200)(-120) + 225 + 3600 - 3000 = 23025; a0 = 720000; a3 = B / 225
    assert "a0 = 720000" in out and "a3 = 102.333" in out
    assert "(23025 s + 720000)" in out


@pytest.mark.parametrize(
    "argv, match",
    [
        (["models", "--mu1", "3"], "mu1 must be a stable pole"),
        (["models", "--kp", "abc"], "invalid float value"),
        (["models", "--kv", "0"], "kv must be positive"),
        ([], "required"),
        (["frobnicate"], "invalid choice"),
    ],
)
def test_bad_input_is_one_line_on_stderr_and_exit_2(argv, match):
    proc = subprocess.run(
        [sys.executable, "-m", "mk3s_control", *argv], capture_output=True, text=True
    )
    assert proc.returncode == 2
    assert match in proc.stderr
    assert proc.stderr.count("\n") == 1 and "Traceback" not in proc.stderr
    assert proc.stdout == ""
