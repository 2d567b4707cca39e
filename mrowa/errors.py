"""Errors the CLI turns into exit codes (0 ok, 1 a check failed, 2 bad usage or input)."""


class InputError(ValueError):
    """Bad input from a user: a CLI value, a file, a key. Exit code 2.

    The message is one line that names the argument, file or field and the problem.
    """


class CheckFailed(RuntimeError):
    """A check the command was asked to make did not hold. Exit code 1."""


class Terminated(BaseException):
    """The process was asked to stop (SIGTERM, SIGHUP): unwound like Ctrl-C, so what
    it started is stopped and cleaned up. Exit code 128 + the signal's number."""

    def __init__(self, signum: int):
        super().__init__(signum)
        self.signum = signum


class OutputError(CheckFailed):
    """An output file could not be written (a full disk, a folder gone): exit code 1.
    The message is one line naming the file; nothing half-written is left under its
    name (mrowa/outfiles.py)."""
