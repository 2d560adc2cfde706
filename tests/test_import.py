"""Start-up: ``import admc`` stays light, yet every public name resolves (fresh interpreters)."""

from __future__ import annotations

import json
import os
import select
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


#: A run long enough (6000 s of flight: ~10 s of work, more on a busy machine) that it is still
#: going when its Ctrl-C arrives, whatever the machine's speed.
SIMULATE = ("simulate", "--controller", "admc", "--scenario", "step", "--t-end", "6000")

#: Safety net against a hung child only: no verdict depends on it.
HANG = 180.0


def _sigint_default() -> None:
    # a runner started in the background ignores SIGINT, and its children inherit that
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _read_until(fd: int, done: bytes, proc: subprocess.Popen[bytes]) -> bytes:
    """Read ``fd`` until ``done`` appears in what was read (the event a test waits for)."""
    seen = b""
    deadline = time.monotonic() + HANG
    while done not in seen:
        left = deadline - time.monotonic()
        ready, _, _ = select.select([fd], [], [], max(left, 0.0))
        chunk = os.read(fd, 4096) if ready else b""
        if not chunk:  # EOF (the child died or closed it) or the safety net
            proc.kill()
            _, err = proc.communicate(timeout=60)
            pytest.fail(f"never saw {done!r}; read {seen!r}; stderr {err!r}")
        seen += chunk
    return seen


def _interrupt_until_it_exits(proc: subprocess.Popen[bytes]) -> str:
    """Ctrl-C now, and again while the child runs on: about one run in ten loses the first
    SIGINT (it lands inside an extension's call, which swallows it; noted in the issue), and a
    user presses Ctrl-C again. Returns the rest of stderr."""
    deadline = time.monotonic() + HANG
    proc.send_signal(signal.SIGINT)
    while True:
        try:
            proc.wait(timeout=2.0)
            break
        except subprocess.TimeoutExpired:
            if time.monotonic() > deadline:
                proc.kill()
                break
            proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    return err.decode()


def _check_one_line(proc: subprocess.Popen[bytes], err: str, line: str) -> list[str]:
    assert proc.returncode == 130, err
    assert "Traceback" not in err
    lines = err.strip().splitlines()
    assert lines[-1] == line, lines
    return lines


@pytest.mark.skipif(os.name != "posix", reason="sends SIGINT, a POSIX signal")
def test_ctrl_c_while_a_command_imports_is_one_line() -> None:
    """SIGINT once ``main`` has parsed the command, while it imports CasADi, python-control
    and the solvers (it waits for the CLI's ``ADMC_TEST_READY_FD`` byte, not for a delay):
    exit 130 (not death by SIGINT, which CPython chooses at exit when a KeyboardInterrupt
    crossed an extension's import; cli._forget_interrupt) and one line on stderr."""
    read_end, write_end = os.pipe()
    try:
        proc = subprocess.Popen(
            [sys.executable, "-m", "admc", *SIMULATE],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            env={**os.environ, "ADMC_TEST_READY_FD": str(write_end)},
            pass_fds=(write_end,),
            preexec_fn=_sigint_default,
        )
        os.close(write_end)  # the child holds the only write end: EOF if it dies first
        assert _read_until(read_end, b"\n", proc) == b"simulate\n"
    finally:
        os.close(read_end)
    err = _interrupt_until_it_exits(proc)
    lines = _check_one_line(proc, err, "admc simulate: interrupted")
    # Ctrl-C is held until the imports end and then stops the command before it starts, but a
    # lost first SIGINT lets it start: it first says what it simulates
    assert all(line.startswith("simulating ") for line in lines[:-1]), lines


@pytest.mark.skipif(os.name != "posix", reason="sends SIGINT, a POSIX signal")
def test_ctrl_c_while_a_command_simulates_is_one_line() -> None:
    """SIGINT once the command has said on stderr what it simulates (an event, not a delay):
    exit 130 and the one line ``admc simulate: interrupted`` after that progress line."""
    proc = subprocess.Popen(
        [sys.executable, "-m", "admc", *SIMULATE],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        preexec_fn=_sigint_default,
    )
    assert proc.stderr is not None
    # the raw descriptor, not proc.stderr's buffer, so that select sees every byte
    head = _read_until(proc.stderr.fileno(), b"\n", proc).decode()
    assert head.startswith("simulating admc on step"), head
    err = head + _interrupt_until_it_exits(proc)
    lines = _check_one_line(proc, err, "admc simulate: interrupted")
    assert all(line.startswith("simulating ") for line in lines[:-1]), lines


#: Run ``python -m admc simulate`` in a child that stops, before ``main`` parses anything, in
#: ``stop_here``: it tells the test on the ready descriptor, then blocks reading a pipe that
#: nobody writes to, where the test's SIGINT raises KeyboardInterrupt.
_STOPPED_EARLY = """
import os, runpy, sys
READY, BLOCK = {ready}, {block}
def stop_here():
    os.write(READY, b"stopped\\n")
    os.close(READY)
    os.read(BLOCK, 1)
{where}
sys.argv = ["admc", *{args!r}]
runpy.run_module("admc", run_name="__main__", alter_sys=True)
"""

_WHERE = {
    # the guard of admc/__main__.py: Ctrl-C while it imports admc.apps.cli
    "importing the cli": (
        "class Stop:\n"
        "    def find_spec(self, name, path=None, target=None):\n"
        "        if name == 'admc.apps.cli':\n"
        "            stop_here()\n"
        "sys.meta_path.insert(0, Stop())\n"
    ),
    # main's own guard: Ctrl-C while it builds the parser, before the command is known
    "building the parser": (
        "import admc.apps.cli as cli\n"
        "build = cli.build_parser\n"
        "def stopped():\n"
        "    stop_here()\n"
        "    return build()\n"
        "cli.build_parser = stopped\n"
    ),
}


@pytest.mark.skipif(os.name != "posix", reason="sends SIGINT, a POSIX signal")
@pytest.mark.parametrize("where", sorted(_WHERE))
def test_ctrl_c_before_the_command_is_parsed_is_one_line(where: str) -> None:
    """SIGINT before the command is known (the child is stopped there until it arrives):
    exit 130 and exactly ``admc: interrupted``, no traceback."""
    ready_r, ready_w = os.pipe()
    block_r, block_w = os.pipe()
    code = _STOPPED_EARLY.format(ready=ready_w, block=block_r, where=_WHERE[where], args=SIMULATE)
    try:
        proc = subprocess.Popen(
            [sys.executable, "-c", code],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            pass_fds=(ready_w, block_r),
            preexec_fn=_sigint_default,
        )
        os.close(ready_w)
        os.close(block_r)
        assert _read_until(ready_r, b"\n", proc) == b"stopped\n"
        err = _interrupt_until_it_exits(proc)
    finally:
        os.close(ready_r)
        os.close(block_w)
    assert _check_one_line(proc, err, "admc: interrupted") == ["admc: interrupted"]
