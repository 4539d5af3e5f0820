"""The one exception type luxsim raises for bad input."""

from __future__ import annotations

__all__ = ["LuxsimError", "InputError", "MemoryLimitError"]


class LuxsimError(Exception):
    """Base class of luxsim's own errors.  The CLI prints ``str(err)`` on one line, exit 2."""


class InputError(LuxsimError):
    """Bad input: the message names the file or prim and what is wrong with it.

    Parameters
    ----------
    where : str
        File path, ``file:line`` or prim path.
    what : str
        What is wrong, in words a user can act on.
    """

    def __init__(self, where: str, what: str) -> None:
        self.where = str(where)
        self.what = str(what)
        super().__init__(f"{self.where}: {self.what}")


class MemoryLimitError(InputError):
    """The memory guard's refusal (:func:`luxsim.memory_guard.check_memory`): the solve would need
    more than ``--max-memory``; raised before allocating, so a ``--target-error`` loop can stop at
    its last step instead (:func:`luxsim.target.solve_to_target`)."""
