"""The output-folder check every ``luxsim`` subcommand makes before it starts work."""

from __future__ import annotations

from luxsim.output_set import MANIFEST, check_replaceable, check_writable

__all__ = ["check_output_dir"]


def check_output_dir(out: str, replaceable: bool = False, manifest: str = MANIFEST,
                     legacy: tuple[str, ...] | None = None, flag: str = "--out") -> None:
    """Fail before any work if ``out`` cannot become a writable folder (nothing is created).

    With ``replaceable`` (a command that writes an output set) it must also be absent, empty or
    hold only a previous luxsim set of that command (its manifest ``manifest``).

    Raises
    ------
    InputError
        ``out`` exists and is not a folder, or neither it nor its nearest existing parent is a
        writable folder, or it holds files that are not a luxsim output set (the set is replaced
        as a whole, :mod:`luxsim.output_set`).
    """
    check_writable(out, flag)
    if replaceable:
        check_replaceable(out, flag, manifest, legacy)
