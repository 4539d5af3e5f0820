"""The bad-input corpus (tests/bad_inputs/make_corpus.py): every case ends with its exact status and
message, in one line for errors, and never with a traceback or an internal error."""

import contextlib
import io
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent / "bad_inputs"))
import make_corpus  # noqa: E402

from luxsim_cli.main import main  # noqa: E402


def run_case(argv):
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = main(list(argv))
        except SystemExit as e:  # argparse: exit 2 with its usage line
            code = e.code if isinstance(e.code, int) else 2
    return code, out.getvalue(), err.getvalue()


def check(case, code, stdout, stderr):
    """The list of what is wrong with one case's outcome (empty: as required)."""
    wrong = []
    if "Traceback" in stderr or "Traceback" in stdout or code == 70 or "internal error" in stderr:
        wrong.append("traceback / internal error")
    if code != case.status:
        wrong.append(f"status {code}, wanted {case.status}")
    if case.needle not in stderr:
        wrong.append(f"stderr lacks {case.needle!r}")
    for f in case.forbid:
        if f in stderr:
            wrong.append(f"stderr has {f!r}")
    if case.status == 2 and case.argv and case.argv[0] in ("solve", "calibrate", "validate", "export", "tradeoff"):
        lines = [l for l in stderr.splitlines() if l.strip()]
        argparse_err = any(l.startswith("usage:") for l in lines)
        if not argparse_err and len(lines) != 1:
            wrong.append(f"{len(lines)} stderr lines, wanted 1")
    return wrong


def test_corpus_every_case_as_required(tmp_path):
    cases = make_corpus.build(tmp_path / "corpus")
    groups = sorted({c.group for c in cases})
    assert len(cases) >= 80 and len({c.id for c in cases}) == len(cases)
    t0 = time.monotonic()
    failures, tracebacks = [], 0
    for c in cases:
        code, out, err = run_case(c.argv)
        wrong = check(c, code, out, err)
        tracebacks += "Traceback" in err or code == 70
        if wrong:
            failures.append(f"{c.id}: {'; '.join(wrong)}\n    stderr: {err.strip()[-400:]}")
    print(f"\nbad-input corpus: {len(cases)} cases ({', '.join(f'{g} {sum(c.group == g for c in cases)}' for g in groups)}) "
          f"in {time.monotonic() - t0:.1f} s; {len(failures)} not as required; {tracebacks} tracebacks")
    assert not failures, "\n".join(failures)
    assert tracebacks == 0


def test_an_error_case_writes_nothing(tmp_path):
    cases = {c.id: c for c in make_corpus.build(tmp_path / "corpus")}
    c = cases["light_width_nan"]
    code, _, _ = run_case(c.argv)
    assert code == 2 and not Path(c.argv[c.argv.index("--out") + 1]).exists()
