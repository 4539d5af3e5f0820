"""One run's output files as one set, moved into the output folder together.

A run writes every file into a staging folder beside the output folder, ``OUT.tmp-<run_id>/``,
then swaps the two folders with one ``renameat2(RENAME_EXCHANGE)`` (Linux; elsewhere two renames
with SIGTERM and SIGINT blocked between them) and deletes the old set.  A reader of ``OUT/`` sees
the complete previous set or the complete new set, never a mix.  A run killed while it writes
leaves its staging folder, which the CLI's SIGTERM handler removes (``luxsim_cli.guard``) and the
next run removes otherwise.  The manifest (``results.json`` for a solve) lists every other file of
the set with its SHA-256 and carries the run id.  See ``docs/output-set.md``.

Each command has its own manifest name (``report.json`` for validate / calibrate, ``manifest.json``
for export radiance, ``tradeoff.json``); a folder is replaceable only by the command whose set it
holds.  Files that go beside each other in a folder the run does not own (``luxsim render -o
view.exr``: the EXR, the PNG and ``view.json``) are a :class:`FileSet`: staged in a hidden folder
and moved in one rename each with SIGTERM/SIGINT held from the first to the last.

Other writers add files through one object::

    with OutputSet("out") as out:
        out.add_text("report.html", html)
        out.add_bytes("image.png", data)
        writer(out.path("layer.usda")); out.add_written("layer.usda")
        paths = out.commit({"run_id": out.run_id, ...})   # the manifest, written last
"""

from __future__ import annotations

import ctypes
import errno
import hashlib
import json
import os
import re
import secrets
import shutil
import signal
import time
from contextlib import contextmanager
from datetime import datetime, timezone
from fnmatch import fnmatch
from pathlib import Path

from .errors import InputError

__all__ = ["OutputSet", "FileSet", "new_run_id", "check_replaceable", "check_writable", "recover", "sha256_file",
           "verify_set", "verify_files", "recover_files", "MANIFEST", "LEGACY_PATTERNS", "TEMP_PATTERNS"]

#: The manifest of a solve's set: lists the other files with their hashes.
MANIFEST = "results.json"
#: Names luxsim wrote before sets had a manifest (so an old output folder is still "ours").
LEGACY_PATTERNS = ("results.json", "sensors.csv", "patches.csv", "luxmap_*.png", "luxsim_results.usda",
                   "report.html", ".*.tmp*", ".luxmap_*", ".luxsim_results.*")
#: Temporary names of luxsim's earlier one-file-at-a-time writers (always luxsim's own).
TEMP_PATTERNS = (".*.tmp*", ".*.tmp.png")
#: Test hook: seconds to sleep before each file and before the swap (the SIGTERM test).
DELAY_ENV = "LUXSIM_TEST_WRITE_DELAY_S"

_RUN_ID = re.compile(r"^\d{8}T\d{6}Z-\d+-[0-9a-f]{6}$")
_SIDE = re.compile(r"\.(tmp|old)-(\d{8}T\d{6}Z-(\d+)-[0-9a-f]{6})$")


def new_run_id() -> str:
    """``<UTC time>-<pid>-<6 hex>``, e.g. ``20261216T170102Z-4711-3fa9c1``: unique, sortable."""
    now = datetime.now(timezone.utc).strftime("%Y%m%dT%H%M%SZ")
    return f"{now}-{os.getpid()}-{secrets.token_hex(3)}"


def sha256_file(path: str | os.PathLike) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _pid_alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _siblings(final: Path) -> list[tuple[Path, str, str, int]]:
    """Staging (``tmp``) and old (``old``) folders of ``final``: (path, kind, run_id, pid)."""
    out = []
    if not final.parent.is_dir():
        return out
    for p in final.parent.iterdir():
        if not p.name.startswith(final.name + "."):
            continue
        m = _SIDE.search(p.name)
        if m and p.name == f"{final.name}.{m.group(1)}-{m.group(2)}" and p.is_dir():
            out.append((p, m.group(1), m.group(2), int(m.group(3))))
    return out


def recover(out_dir: str | os.PathLike, manifest: str = MANIFEST) -> None:
    """Clean up after runs that were killed without cleaning (SIGKILL, power loss of the process).

    A dead run's staging folder is removed (the output folder still has the previous set), except
    when the output folder is missing and a dead run's old folder exists: the run was killed
    between its two renames, so its staging folder is complete and is moved in (roll forward).
    """
    final = Path(os.path.realpath(out_dir))
    dead = [(p, kind, rid) for p, kind, rid, pid in _siblings(final) if not _pid_alive(pid)]
    if not final.exists():
        olds = {rid for _, kind, rid in dead if kind == "old"}
        for p, kind, rid in dead:
            if kind == "tmp" and rid in olds and (p / manifest).is_file():
                os.rename(p, final)
                break
        else:
            for p, kind, rid in sorted(dead, key=lambda x: x[2], reverse=True):
                if kind == "old":
                    os.rename(p, final)
                    break
    for p, kind, rid in dead:
        if p.exists():
            shutil.rmtree(p, ignore_errors=True)


def _set_names(final: Path, manifest: str = MANIFEST) -> set[str] | None:
    """Top-level names of the luxsim set in ``final`` (from its manifest), None without one."""
    m = final / manifest
    if not m.is_file():
        return None
    try:
        files = json.loads(m.read_text(encoding="utf-8")).get("files")
    except (OSError, ValueError, AttributeError):
        return None
    if not isinstance(files, list):
        return None
    names = {manifest}
    for f in files:
        if isinstance(f, dict) and isinstance(f.get("name"), str):
            names.add(f["name"].split("/", 1)[0])
    return names


def check_writable(out: str | os.PathLike, flag: str = "--out", folder: bool = True) -> None:
    """Fail unless ``out`` can become a writable folder (``folder``) or file; nothing is created.

    Raises
    ------
    InputError
        Naming ``out`` and ``flag``: it exists with the wrong kind, or neither it nor its nearest
        existing parent is a writable folder.
    """
    p = Path(out).absolute()
    if folder and p.exists() and not p.is_dir():
        raise InputError(str(out), f"{flag} exists and is not a folder")
    if not folder and p.is_dir():
        raise InputError(str(out), f"{flag} is a folder, not a file name")
    parent = p.parent  # the staging folder goes beside ``out``
    while not parent.exists():
        parent = parent.parent
    if not parent.is_dir() or not os.access(parent, os.W_OK | os.X_OK):
        raise InputError(str(out), f"{flag} cannot be created or written ({parent} is not a writable folder)")


def check_replaceable(out_dir: str | os.PathLike, flag: str = "--out", manifest: str = MANIFEST,
                      legacy: tuple[str, ...] | None = None) -> None:
    """Fail unless ``out_dir`` is absent, empty or holds only a luxsim output set.

    The whole folder is replaced by the new set, so anything else in it would be lost; and the
    folder must not be (or contain) the current working folder.

    Parameters
    ----------
    out_dir : path
    flag : str
        The command-line flag named in the error.
    manifest : str
        The manifest's file name of this command's sets (``results.json``, ``report.json``, ...):
        the names it lists are the previous set's.
    legacy : tuple of str, optional
        fnmatch patterns of names the command wrote before it wrote sets (also "ours");
        default :data:`LEGACY_PATTERNS` for ``results.json``, else :data:`TEMP_PATTERNS`.

    Raises
    ------
    InputError
        Naming ``flag``, the folder and the first foreign entries.
    """
    final = Path(os.path.realpath(out_dir))
    if not final.exists():
        return
    if not final.is_dir():
        raise InputError(flag, f"{out_dir} exists and is not a folder")
    cwd = Path(os.path.realpath(os.getcwd()))
    if cwd == final or final in cwd.parents:
        raise InputError(flag, f"{out_dir} is (or contains) the current folder; luxsim replaces the output folder "
                               f"as a whole: choose a new or empty folder")
    if legacy is None:
        legacy = LEGACY_PATTERNS if manifest == MANIFEST else TEMP_PATTERNS
    ours = _set_names(final, manifest) or set()
    foreign = sorted(p.name for p in final.iterdir()
                     if p.name not in ours and not any(fnmatch(p.name, pat) for pat in legacy))
    if foreign:
        shown = ", ".join(foreign[:3]) + (" ..." if len(foreign) > 3 else "")
        raise InputError(flag, f"{out_dir} holds {len(foreign)} entr{'y' if len(foreign) == 1 else 'ies'} that "
                               f"are not part of a luxsim output set ({shown}); luxsim replaces the output folder "
                               f"as a whole: choose a new or empty folder")


@contextmanager
def _signals_blocked():
    """Block SIGTERM/SIGINT in this thread (delivered when the block ends)."""
    sigs = {signal.SIGTERM, signal.SIGINT}
    try:
        old = signal.pthread_sigmask(signal.SIG_BLOCK, sigs)
    except (AttributeError, OSError, ValueError):  # pragma: no cover - platforms without it
        old = None
    try:
        yield
    finally:
        if old is not None:
            signal.pthread_sigmask(signal.SIG_SETMASK, old)


def _exchange(a: Path, b: Path) -> bool:
    """Atomically swap two paths (Linux ``renameat2(..., RENAME_EXCHANGE)``); False if unsupported."""
    try:
        fn = ctypes.CDLL(None, use_errno=True).renameat2
    except (AttributeError, OSError):
        return False
    at_fdcwd, rename_exchange = -100, 2
    if fn(at_fdcwd, os.fsencode(a), at_fdcwd, os.fsencode(b), rename_exchange) == 0:
        return True
    e = ctypes.get_errno()
    if e in (errno.ENOSYS, errno.EINVAL, errno.ENOTSUP, errno.EOPNOTSUPP, errno.EPERM):
        return False
    raise OSError(e, os.strerror(e), str(b))


def _delay() -> None:
    d = os.environ.get(DELAY_ENV)
    if d:
        time.sleep(float(d))


class OutputSet:
    """A staging folder for one run's files, committed into ``out_dir`` as one set.

    Parameters
    ----------
    out_dir : path
        The output folder.  Absent, empty, or holding a previous luxsim set (anything else is
        refused, see :func:`check_replaceable`).
    run_id : str, optional
        Default :func:`new_run_id`.

    Attributes
    ----------
    run_id : str
    final : Path
        The output folder (symlinks resolved).
    staging : Path
        ``<out_dir>.tmp-<run_id>``, beside it (same file system, so the swap is a rename).
    """

    def __init__(self, out_dir: str | os.PathLike, run_id: str | None = None, flag: str = "--out",
                 manifest: str = MANIFEST, legacy: tuple[str, ...] | None = None) -> None:
        self.run_id = run_id or new_run_id()
        if not _RUN_ID.match(self.run_id):
            raise ValueError(f"run id {self.run_id!r} does not look like new_run_id()")
        # the staging folder's own id names this process (recover() tells live runs from dead
        # ones by it), also when the set carries an earlier run's id (luxsim report DIR)
        self.stage_id = self.run_id if run_id is None else new_run_id()
        self.manifest = manifest
        self.legacy = legacy
        self.flag = flag
        self.out_dir = str(out_dir)
        self.final = Path(os.path.realpath(out_dir))
        check_replaceable(out_dir, flag, manifest, legacy)
        self.final.parent.mkdir(parents=True, exist_ok=True)
        recover(self.final, manifest)
        self.staging = self.final.parent / f"{self.final.name}.tmp-{self.stage_id}"
        self.staging.mkdir()
        self.names: list[str] = []
        self.committed = False

    # ------------------------------------------------------------------ adding files
    def path(self, name: str) -> Path:
        """Where a writer that needs a file name writes ``name`` (then call :meth:`add_written`)."""
        _delay()
        return self._target(name)

    def _target(self, name: str) -> Path:
        parts = Path(name).parts
        if not parts or Path(name).is_absolute() or ".." in parts or name == self.manifest:
            raise ValueError(f"bad output-set file name {name!r}")
        p = self.staging / name
        p.parent.mkdir(parents=True, exist_ok=True)
        return p

    def add_written(self, name: str) -> Path:
        """Register a file a writer put at :meth:`path` ``(name)``."""
        p = self.staging / name
        if not p.is_file():
            raise FileNotFoundError(errno.ENOENT, "not written", str(p))
        if name not in self.names:
            self.names.append(name)
        return self.final / name

    def add_bytes(self, name: str, data: bytes) -> Path:
        _delay()
        self._target(name).write_bytes(data)
        return self.add_written(name)

    def add_text(self, name: str, text: str) -> Path:
        _delay()
        with open(self._target(name), "w", encoding="utf-8", newline="") as f:
            f.write(text)
        return self.add_written(name)

    def add_file(self, name: str, src: str | os.PathLike) -> Path:
        """Copy an existing file into the set."""
        _delay()
        shutil.copyfile(src, self._target(name))
        return self.add_written(name)

    # ------------------------------------------------------------------ commit / abort
    def file_table(self) -> list[dict]:
        """``[{name, sha256, bytes}]`` of every file added so far."""
        return [{"name": n, "sha256": sha256_file(self.staging / n), "bytes": (self.staging / n).stat().st_size}
                for n in self.names]

    def commit(self, manifest: dict, name: str | None = None) -> dict[str, Path]:
        """Write the manifest (with ``run_id`` and ``files``) and move the set into place.

        Parameters
        ----------
        manifest : dict
            JSON-able; ``run_id`` and ``files`` are set here.
        name : str, optional
            File name of the manifest; must be the set's (default: the ``manifest`` given to the
            constructor, ``results.json`` unless told otherwise).

        Returns
        -------
        dict
            File name -> its final path, the manifest first.
        """
        name = name or self.manifest
        if name != self.manifest:
            raise ValueError(f"manifest {name!r} is not the set's ({self.manifest!r})")
        manifest = dict(manifest)
        manifest["run_id"] = self.run_id
        manifest["files"] = self.file_table()
        _delay()
        with open(self.staging / name, "w", encoding="utf-8", newline="") as f:
            f.write(json.dumps(manifest, indent=1))
        _delay()
        check_replaceable(self.out_dir, self.flag, self.manifest, self.legacy)  # nothing foreign appeared meanwhile
        self._swap()
        return {name: self.final / name, **{n: self.final / n for n in self.names}}

    def _swap(self) -> None:
        with _signals_blocked():  # the swap and the removal of the old set are not interrupted
            if not self.final.exists():
                os.rename(self.staging, self.final)
            elif _exchange(self.staging, self.final):
                shutil.rmtree(self.staging)  # now holds the previous set
            else:
                old = self.final.parent / f"{self.final.name}.old-{self.stage_id}"
                os.rename(self.final, old)
                os.rename(self.staging, self.final)
                shutil.rmtree(old)
            self.committed = True

    def abort(self) -> None:
        """Remove the staging folder (the output folder keeps the previous set)."""
        with _signals_blocked():
            if not self.committed and self.staging.exists():
                shutil.rmtree(self.staging, ignore_errors=True)

    def __enter__(self) -> "OutputSet":
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if not self.committed:
            self.abort()


def verify_set(out_dir: str | os.PathLike, manifest: str = MANIFEST) -> str:
    """Check that ``out_dir`` holds exactly one complete set; returns its run id.

    Raises
    ------
    InputError
        A listed file is missing or its hash differs, a file is not listed, or a staging / old
        folder of the set is left beside it.
    """
    final = Path(os.path.realpath(out_dir))
    m = json.loads((final / manifest).read_text(encoding="utf-8"))
    listed = {f["name"]: f["sha256"] for f in m["files"]}
    for name, digest in listed.items():
        p = final / name
        if not p.is_file() or sha256_file(p) != digest:
            raise InputError(str(p), f"not the file of run {m['run_id']} (missing or its SHA-256 differs)")
    present = {str(p.relative_to(final)) for p in final.rglob("*") if p.is_file()}
    extra = sorted(present - set(listed) - {manifest})
    if extra:
        raise InputError(str(final), f"files not in the set of run {m['run_id']}: {extra[:5]}")
    left = [str(p) for p, *_ in _siblings(final)]
    if left:
        raise InputError(str(final), f"temporary folders left beside it: {left}")
    return m["run_id"]


#: Marker a :class:`FileSet` writes into its staging folder just before it moves the files in.
_COMMITTING = ".committing"


def _file_stagings(folder: Path, manifest: str) -> list[tuple[Path, int]]:
    """Staging folders ``.<manifest>.tmp-<id>`` of :class:`FileSet` runs in ``folder``: (path, pid)."""
    out = []
    if not folder.is_dir():
        return out
    prefix = f".{manifest}.tmp-"
    for p in folder.iterdir():
        if p.name.startswith(prefix) and p.is_dir():
            rid = p.name[len(prefix):]
            if _RUN_ID.match(rid):
                out.append((p, int(rid.split("-")[1])))
    return out


def _move_in(staging: Path, folder: Path, manifest: str) -> None:
    """Move every file of a committing :class:`FileSet` staging folder into ``folder``, the manifest last."""
    names = sorted(n for n in os.listdir(staging) if n not in (manifest, _COMMITTING))
    for n in names + ([manifest] if (staging / manifest).exists() else []):
        os.replace(staging / n, folder / n)
    shutil.rmtree(staging, ignore_errors=True)


def recover_files(folder: str | os.PathLike, manifest: str) -> None:
    """:func:`recover` for :class:`FileSet`: a dead run's staging folder is removed, or, when it
    was killed (SIGKILL) while moving its files in, its remaining files are moved in (roll forward)."""
    folder = Path(os.path.realpath(folder))
    for p, pid in _file_stagings(folder, manifest):
        if _pid_alive(pid):
            continue
        if (p / _COMMITTING).exists():
            _move_in(p, folder, manifest)
        shutil.rmtree(p, ignore_errors=True)


class FileSet(OutputSet):
    """One run's files beside each other in a folder the run does not own (``luxsim render -o
    view.exr``: ``view.exr``, ``view.png`` and the manifest ``view.json``).

    The folder is the user's (it may be the current one and hold anything), so it cannot be
    swapped as a whole.  The files are staged in ``<folder>/.<manifest>.tmp-<id>/`` and moved in
    by one rename each, the manifest last, with SIGTERM and SIGINT blocked until the last one
    (microseconds); a file the previous manifest listed and the new set lacks is removed if it is
    unchanged.  A run killed by SIGKILL while moving leaves a marker that makes the next run finish
    the move (:func:`recover_files`).  See ``docs/output-set.md``.

    Parameters
    ----------
    manifest_path : path
        The manifest, e.g. ``view.json``; its folder must exist.
    run_id, flag
        As for :class:`OutputSet`.
    """

    def __init__(self, manifest_path: str | os.PathLike, run_id: str | None = None, flag: str = "--out") -> None:
        self.run_id = run_id or new_run_id()
        if not _RUN_ID.match(self.run_id):
            raise ValueError(f"run id {self.run_id!r} does not look like new_run_id()")
        self.stage_id = self.run_id if run_id is None else new_run_id()
        p = Path(manifest_path)
        self.manifest = p.name
        self.flag = flag
        self.legacy = None
        self.out_dir = str(p.parent)
        self.final = Path(os.path.realpath(p.parent))
        if not self.final.is_dir():
            raise InputError(str(manifest_path), f"{flag}: folder {p.parent} does not exist")
        recover_files(self.final, self.manifest)
        self.staging = self.final / f".{self.manifest}.tmp-{self.stage_id}"
        self.staging.mkdir()
        self.names = []
        self.committed = False

    def _target(self, name: str) -> Path:
        if Path(name).name != name or name in (self.manifest, _COMMITTING, "", ".", ".."):
            raise ValueError(f"bad file-set file name {name!r}")
        return self.staging / name

    def commit(self, manifest: dict, name: str | None = None) -> dict[str, Path]:
        """Write the manifest (with ``run_id`` and ``files``) and move every file into place."""
        if name not in (None, self.manifest):
            raise ValueError(f"manifest {name!r} is not the set's ({self.manifest!r})")
        manifest = dict(manifest)
        manifest["run_id"] = self.run_id
        manifest["files"] = self.file_table()
        _delay()
        with open(self.staging / self.manifest, "w", encoding="utf-8", newline="") as f:
            f.write(json.dumps(manifest, indent=1))
        _delay()
        previous = self._previous_files()
        with _signals_blocked():
            (self.staging / _COMMITTING).touch()
            _move_in(self.staging, self.final, self.manifest)
            for n, digest in previous.items():  # the previous set's files this one does not have
                p = self.final / n
                if n not in self.names and p.is_file() and sha256_file(p) == digest:
                    p.unlink()
            self.committed = True
        return {self.manifest: self.final / self.manifest, **{n: self.final / n for n in self.names}}

    def _previous_files(self) -> dict[str, str]:
        try:
            m = json.loads((self.final / self.manifest).read_text(encoding="utf-8"))
            return {f["name"]: f["sha256"] for f in m["files"]
                    if isinstance(f.get("name"), str) and Path(f["name"]).name == f["name"]}
        except (OSError, ValueError, KeyError, TypeError, AttributeError):
            return {}


def verify_files(manifest_path: str | os.PathLike) -> str:
    """Check a :class:`FileSet`: every listed file present with its hash, no staging folder left.

    Returns
    -------
    str
        The run id.

    Raises
    ------
    InputError
        A listed file is missing or differs, or a staging folder is left beside it.
    """
    p = Path(manifest_path)
    folder = Path(os.path.realpath(p.parent))
    m = json.loads(p.read_text(encoding="utf-8"))
    for f in m["files"]:
        q = folder / f["name"]
        if not q.is_file() or sha256_file(q) != f["sha256"]:
            raise InputError(str(q), f"not the file of run {m['run_id']} (missing or its SHA-256 differs)")
    left = [str(s) for s, _ in _file_stagings(folder, p.name)]
    if left:
        raise InputError(str(folder), f"temporary folders left beside it: {left}")
    return m["run_id"]
