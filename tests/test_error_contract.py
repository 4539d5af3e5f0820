"""The exit-status contract (docs/error-contract.md): one line per failure, --debug for tracebacks,
a solve that does not converge exits 3 and says so."""

import json
import subprocess
import sys

import pytest

from luxsim_cli import guard
from luxsim_cli.main import main


@pytest.fixture(scope="module")
def room(tmp_path_factory):
    from usdtools import box_room, new_stage, rect_light
    path = tmp_path_factory.mktemp("room") / "room.usda"
    st = new_stage(path)
    box_room(st, "/World/Room", (2, 2, 2))
    rect_light(st, "/World/Lamp", (1, 1, 1.99), 0.4, 0.4, flux=1000)
    st.GetRootLayer().Save()
    return path


def test_unexpected_exception_is_one_line_with_a_pointer_to_debug(room, tmp_path, monkeypatch, capsys):
    import luxsim

    def boom(*a, **k):
        raise ValueError("cannot reshape array of size 0 into shape (3)")

    monkeypatch.setattr(luxsim, "solve", boom)
    code = main(["solve", str(room), "--quality", "draft", "--out", str(tmp_path / "o"), "--quiet"])
    err = capsys.readouterr().err
    assert code == guard.EXIT_INTERNAL == 70
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err
    assert "internal error ValueError: cannot reshape" in lines[0] and "--debug" in lines[0]
    with pytest.raises(ValueError, match="cannot reshape"):
        main(["--debug", "solve", str(room), "--quality", "draft", "--out", str(tmp_path / "o"), "--quiet"])


@pytest.mark.parametrize("exc, status, needle", [
    (KeyboardInterrupt(), 130, "interrupted"), (guard.Terminated(), 143, "terminated"),
    (MemoryError("Unable to allocate 17.9 GiB"), 70, "out of memory"),
    (PermissionError(13, "Permission denied", "/ro/out"), 2, "/ro/out: Permission denied")])
def test_each_ending_has_its_status_and_one_line(exc, status, needle, capsys):
    def fn():
        raise exc
    assert guard.run_guarded(fn) == status
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and needle in err[0]


def test_a_solve_that_does_not_converge_exits_3_and_says_so(room, tmp_path):
    out = tmp_path / "o"
    r = subprocess.run([sys.executable, "-m", "luxsim_cli.main", "solve", str(room), "--quality", "draft",
                        "--tolerance", "1e-300", "--no-mesh-error", "--quiet", "--out", str(out)],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == guard.EXIT_NOT_CONVERGED == 3, r.stderr
    assert "the solve did not converge" in r.stderr and "Traceback" not in r.stderr
    res = json.loads((out / "results.json").read_text())
    assert res["solver"]["converged"] is False


#: A job that receives a SIGTERM where it would be dropped (``{trigger}``, set up by ``{setup}``),
#: then goes on: the re-sent signal must stop it in the loop, before "ran to the end".
_DROPPED_SIGTERM_SCRIPT = r"""
import os, pathlib, signal, sys, tempfile, time, traceback
from luxsim_cli import guard
{setup}
def job():
{trigger}
    for _ in range(200):  # the run goes on; the re-sent signal must stop it here
        time.sleep(0.01)
    print("ran to the end", file=sys.stderr)
    return 0

previous = guard.install_sigterm()
sys.exit(guard.run_guarded(job))
"""

_FINALISER_SETUP = r"""
class Slow:
    def __del__(self):  # a finaliser (like matplotlib's weakref callbacks) the SIGTERM lands in
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(0.05)
"""
_FINALISER_TRIGGER = r"""
    obj = Slow()
    del obj  # the Terminated raised in __del__ is one Python would print and drop
"""

_IMPORT_SETUP = r"""
folder = pathlib.Path(tempfile.mkdtemp())
(folder / "slow_module.py").write_text(
    "import os, signal, time\n"
    "os.kill(os.getpid(), signal.SIGTERM)  # the signal lands while this module is imported\n"
    "time.sleep(0.05)\n")
sys.path.insert(0, str(folder))
"""
_IMPORT_TRIGGER = r"""
    try:  # as USD's C++ module loader does: print what the import raised, and go on
        import slow_module  # noqa: F401
    except BaseException:
        traceback.print_exc()
"""


def _assert_terminated_in_one_line(setup: str, trigger: str) -> None:
    script = _DROPPED_SIGTERM_SCRIPT.format(setup=setup, trigger=trigger)
    r = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=60)
    assert "Traceback" not in r.stderr and "Exception ignored" not in r.stderr, r.stderr
    assert "ran to the end" not in r.stderr, r.stderr
    assert r.returncode == guard.EXIT_TERMINATED == 143, (r.returncode, r.stderr)
    assert r.stderr.strip() == "luxsim: terminated (SIGTERM)", r.stderr


def test_sigterm_during_an_import_terminates_without_a_traceback():
    """A SIGTERM that arrives while a module is imported by a loader that prints and drops what
    the import raised (USD's Tf script-module loader, run from C++: CI once printed its
    "Error loading lib ar's module ... Traceback ... Terminated" and the run went on) is sent again
    after the import: the run ends with 143 and one line."""
    _assert_terminated_in_one_line(_IMPORT_SETUP, _IMPORT_TRIGGER)


def test_sigterm_in_a_finaliser_still_terminates_without_a_traceback():
    """A SIGTERM that arrives while a finaliser runs (CI once caught one in matplotlib's weakref
    callback: "Exception ignored ... Traceback ... Terminated", and the run went on) ends the run
    with 143 and one line, within a moment."""
    _assert_terminated_in_one_line(_FINALISER_SETUP, _FINALISER_TRIGGER)
