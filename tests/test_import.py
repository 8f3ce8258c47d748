import subprocess
import sys


def test_import_does_no_symbolic_work():
    code = (
        "import sys, mk3s_control; "
        "from mk3s_control.models.kinematics import _jacobian_function as f; "
        "print('sympy' in sys.modules, f.cache_info().currsize)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["False", "0"]


def test_public_names_are_at_top_level():
    import mk3s_control as m

    for name in (
        "forward_kinematics",
        "jacobian",
        "inverse_kinematics",
        "servo_tf",
        "servo_nlsys",
        "goto_compensator",
    ):
        assert callable(getattr(m, name))
    assert set(m.__all__) <= set(dir(m))
