"""Start-up: ``import admc`` stays light, yet every public name resolves (fresh interpreters)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import pytest

import admc

HEAVY = ("control", "matplotlib", "scipy.signal", "pandas", "casadi", "osqp", "daqp")


def _python(code: str) -> str:
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True
    )
    return out.stdout


def test_import_admc_loads_none_of_the_heavy_libraries() -> None:
    loaded = json.loads(
        _python(
            f"import sys, json, admc; print(json.dumps([m for m in {HEAVY!r} if m in sys.modules]))"
        )
    )
    assert loaded == []


def test_the_cli_module_is_light_too() -> None:
    loaded = json.loads(
        _python(
            "import sys, json; from admc.apps import cli; cli.build_parser(); "
            f"print(json.dumps([m for m in {HEAVY!r} if m in sys.modules]))"
        )
    )
    assert loaded == []


def test_the_controllers_and_models_do_not_need_python_control() -> None:
    """Building the DMC, the models and the loops' modules loads neither python-control nor
    scipy.signal (each function that needs them imports them)."""
    loaded = json.loads(
        _python(
            "import sys, json, numpy as np\n"
            "from admc import DMC, ARXModel, Constraints, Quadrotor, dmc_loop, admc_loop\n"
            "import admc.models.linear, admc.models.identification\n"
            "import admc.models.pid, admc.sim.loops\n"
            "s = np.linspace(0.1, 1.0, 30)\n"
            "DMC(s, 5, 2, 0.1, constraints=Constraints(-1, 1, -0.1, 0.1), solver='daqp')\n"
            "ARXModel.from_theta([-1.5, 0.56, 0.06], 2, 1, 0.025).step_response(20)\n"
            "print(json.dumps([m for m in ('control', 'scipy.signal') if m in sys.modules]))"
        )
    )
    assert loaded == []


def test_every_public_name_resolves_to_the_object_of_its_module() -> None:
    """In a fresh interpreter, after importing the modules ``admc.sim.simulate`` and
    ``admc.dmc.solve`` first (the functions ``admc.simulate`` and ``admc.solve`` must stay
    functions): every name of ``__all__`` is the object its module defines."""
    code = (
        "import importlib, json, admc\n"
        "from admc.sim.simulate import simulate\n"
        "import admc.dmc.solve\n"
        "out = {'simulate is the function': admc.simulate is simulate}\n"
        "for name in admc.__all__:\n"
        "    obj = getattr(admc, name)\n"
        "    home = admc._LAZY.get(name)\n"
        "    same = None\n"
        "    if home is not None and name not in admc._MODULES:\n"
        "        same = obj is getattr(importlib.import_module('admc.' + home), name)\n"
        "    out[name] = [type(obj).__name__, same]\n"
        "print(json.dumps(out))\n"
    )
    out = json.loads(_python(code))
    assert out.pop("simulate is the function") is True
    assert sorted(out) == sorted(admc.__all__)
    assert all(same in (None, True) for _, same in out.values())
    assert out["metrics"][0] == "module"
    assert out["simulate"][0] == out["solve"][0] == "function"
    assert out["__version__"][0] == "str"


@pytest.mark.parametrize("name", sorted(admc.__all__))
def test_from_admc_import_each_name(name: str) -> None:
    namespace: dict[str, object] = {}
    exec(f"from admc import {name}", namespace)
    assert namespace[name] is getattr(admc, name)


def test_unknown_names_are_attribute_errors_and_dir_lists_the_public_names() -> None:
    with pytest.raises(AttributeError, match="no_such_name"):
        admc.no_such_name  # noqa: B018
    assert set(admc.__all__) <= set(dir(admc))


@pytest.mark.skipif(os.name != "posix", reason="sends SIGINT, a POSIX signal")
@pytest.mark.parametrize("delay", [0.5, 1.8])
def test_ctrl_c_while_a_command_imports_is_one_line(delay: float) -> None:
    """SIGINT while the command imports CasADi, python-control and the solvers, or simulates:
    exit 130 (not death by SIGINT, which CPython chooses at exit when a KeyboardInterrupt
    crossed an extension's import; cli._forget_interrupt) and one line on stderr."""
    proc = subprocess.Popen(
        # 6000 s of flight: ~10 s of work, so the signal lands before it ends
        [
            sys.executable,
            "-m",
            "admc",
            "simulate",
            "--controller",
            "admc",
            "--scenario",
            "step",
            "--t-end",
            "6000",
        ],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
        # a runner started in the background ignores SIGINT, and its children inherit that
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    time.sleep(delay)
    proc.send_signal(signal.SIGINT)
    # about one run in ten loses the first SIGINT (it lands inside an extension's call, which
    # swallows it; noted in the issue): a user presses Ctrl-C again
    for _ in range(5):
        try:
            proc.wait(timeout=2.0)
            break
        except subprocess.TimeoutExpired:
            proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "Traceback" not in err
    lines = err.strip().splitlines()  # a long run first says what it simulates
    assert lines[-1] == "admc simulate: interrupted"
    assert all(line.startswith("simulating ") for line in lines[:-1]), lines
