"""SIGTERM at random moments during ``luxsim validate`` and ``luxsim render``: every time the
output is the complete previous set or the complete new one (every listed SHA-256 matches, every
file carries the manifest's run id), and no temporary file or folder is left.

Each run is a real ``luxsim`` process (``luxsim_cli.main.main`` with its SIGTERM handler), forked
from a helper process that has imported luxsim once, so 20 trials cost seconds rather than 22
interpreter start-ups.  Kill times are random but seeded (reproducible in CI); most kills land
while the set is being written: the test hook ``LUXSIM_TEST_WRITE_DELAY_S`` pauses before each
file and before the swap.  (A kill that lands while USD's C++ module loader imports a pxr
module makes USD print its own warning with a Python traceback; the helper imports pxr up front, as
a long-running process would have, and ``test_an_error_caused_by_sigterm_still_exits_143`` checks
that the exit status is right even then.)
"""

from __future__ import annotations

import json
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

from luxsim.output_set import verify_files, verify_set
from test_output_set import SCENE
from test_output_sets_commands import image_attr

ZYGOTE = r"""
import json, os, sys
import luxsim, luxsim.view, luxsim.usd.read, luxsim_cli.main as cli, luxsim_validation.suite  # warm imports
import luxsim.usd.camera, luxsim.report.engineer, luxsim.isolux, luxsim.tradeoff
import OpenImageIO
from pxr import Gf, Sdf, Tf, Usd, UsdGeom, UsdLux, UsdShade, Vt  # USD's loader must not be interrupted mid-import
print("ready", flush=True)
for line in sys.stdin:
    req = json.loads(line)
    pid = os.fork()
    if pid == 0:
        code = 99
        try:
            os.environ.update(req["env"])
            os.chdir(req["cwd"])
            os.dup2(os.open(req["stderr"], os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644), 2)
            os.dup2(os.open(os.devnull, os.O_WRONLY), 1)
            code = cli.main(req["argv"])
        finally:
            sys.stdout.flush()
            sys.stderr.flush()
            os._exit(code)
    print(pid, flush=True)
    print(os.waitstatus_to_exitcode(os.waitpid(pid, 0)[1]), flush=True)
"""


class Zygote:
    """Forks ``luxsim`` runs from one warm interpreter; ``start`` returns the run's pid."""

    def __init__(self, cwd: Path) -> None:
        self.cwd = cwd
        self.p = subprocess.Popen([sys.executable, "-c", ZYGOTE], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                  text=True, cwd=cwd)
        assert self.p.stdout.readline().strip() == "ready"

    def start(self, argv: list[str], delay: float, stderr: Path) -> int:
        req = {"argv": argv, "env": {"LUXSIM_TEST_WRITE_DELAY_S": str(delay)}, "cwd": str(self.cwd),
               "stderr": str(stderr)}
        self.p.stdin.write(json.dumps(req) + "\n")
        self.p.stdin.flush()
        return int(self.p.stdout.readline())

    def wait(self) -> int:
        return int(self.p.stdout.readline())

    def close(self) -> None:
        self.p.stdin.close()
        self.p.wait(30)


def _trials(tmp_path, argv, staging_glob, check, n, anytime_s, rng, label):
    """``n`` runs of ``argv``, each killed by SIGTERM: every 4th at a random moment of the whole
    run, the others a random moment after the staging folder appeared (while writing)."""
    z = Zygote(tmp_path)
    err = tmp_path.parent / f"{label}.stderr"
    try:
        assert z.start(argv, 0.0, err) and z.wait() == 0, err.read_text()
        previous = check()
        outcomes = {"previous": 0, "new": 0}
        for k in range(n):
            pid = z.start(argv, 0.05, err)
            if k % 4 == 0:
                time.sleep(rng.uniform(0.0, anytime_s))
            else:
                deadline = time.monotonic() + 60
                while not list(tmp_path.glob(staging_glob)) and time.monotonic() < deadline:
                    time.sleep(0.002)
                time.sleep(rng.uniform(0.0, 0.3))
            try:
                os.kill(pid, signal.SIGTERM)
            except ProcessLookupError:
                pass  # it had finished
            code = z.wait()
            text = err.read_text()
            assert "Traceback" not in text and code in (0, 143, -signal.SIGTERM), (code, text)
            rid = check()  # raises on a mix, a bad hash, a foreign run id or anything left over
            outcomes["previous" if rid == previous else "new"] += 1
            previous = rid
        return outcomes
    finally:
        z.close()


def test_sigterm_during_validate_and_render_leaves_the_previous_or_the_new_set(tmp_path):
    rng = random.Random(1313)
    t0 = time.monotonic()

    vdir = tmp_path / "v"
    vdir.mkdir()
    vout = vdir / "out"

    def check_validate() -> str:
        rid = verify_set(vout, "report.json")  # listed hashes, nothing unlisted, nothing beside it
        assert f"<meta name='luxsim-run-id' content='{rid}'>" in (vout / "report.html").read_text()
        assert f'value="{rid}"' in (vout / "junit.xml").read_text()
        assert sorted(os.listdir(vdir)) == ["out"]
        return rid

    v = _trials(vdir, ["validate", "--case", "CIE171-5.2-diffuse", "--quiet", "--out", str(vout)], "out.tmp-*",
                check_validate, 10, 1.0, rng, "validate")

    rdir = tmp_path / "r"
    rdir.mkdir()
    (rdir / "room.usda").write_text(SCENE)

    def check_render() -> str:
        rid = verify_files(rdir / "view.json")  # listed hashes, no staging folder
        assert image_attr(rdir / "view.exr", "luxsim:run_id") == rid
        assert rid in image_attr(rdir / "view.png", "ImageDescription")
        assert sorted(os.listdir(rdir)) == ["room.usda", "view.exr", "view.json", "view.png"]
        return rid

    r = _trials(rdir, ["render", "room.usda", "-o", "view.exr", "--width", "8", "--quality", "draft",
                       "--no-mesh-error", "--quiet"], ".view.json.tmp-*", check_render, 10, 1.5, rng, "render")
    print(f"\n20 SIGTERM trials in {time.monotonic() - t0:.1f} s: validate {v}, render {r}")
    assert v["previous"] >= 1 and r["previous"] >= 1  # some kills landed before the swap
    assert v["new"] + r["new"] >= 1


def test_an_error_caused_by_sigterm_still_exits_143():
    """A library that catches the SIGTERM's ``Terminated`` and raises its own error (USD's loader,
    interrupted mid-import, did: exit 70 "internal error" in an early version of the test above)."""
    import io

    from luxsim_cli import guard

    def interrupted() -> int:
        try:
            guard._on_sigterm(signal.SIGTERM, None)
        except guard.Terminated:
            raise RuntimeError("Error loading lib vt") from None
        return 0

    err = io.StringIO()
    assert guard.run_guarded(interrupted, stderr=err) == guard.EXIT_TERMINATED
    assert err.getvalue() == "luxsim: terminated (SIGTERM)\n"
    err = io.StringIO()  # the flag belongs to one run: the next one's bug is a bug again
    assert guard.run_guarded(lambda: 1 // 0, stderr=err) == guard.EXIT_INTERNAL and "ZeroDivisionError" in err.getvalue()
