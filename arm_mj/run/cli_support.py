"""What every CLI shares: one-line errors with exit status 2, never a traceback, for
the errors a user can act on, and argument types that check their range at parse time."""

from __future__ import annotations

import argparse
import functools
import math
import sys

_USER_ERRORS = (("arm_mj.env.models", "ModelError"), ("arm_mj.run.checkpoint", "CheckpointError"),
                ("arm_mj.run.loop", "RunMismatchError"), ("arm_mj.run.rundir", "RunDirectoryError"),
                ("arm_mj.env.frames", "RenderError"))


def user_errors() -> tuple[type[BaseException], ...]:
    """The errors whose message says what went wrong and what to do: printed as one line.

    Read from the modules already imported: an error of a module not yet imported cannot
    have been raised. So reporting one imports nothing: not MuJoCo, which a CLI may still
    have to choose MUJOCO_GL for, nor torch, which takes seconds."""
    found = tuple(getattr(sys.modules[module], name) for module, name in _USER_ERRORS if module in sys.modules)
    return (*found, ValueError, OSError)


def one_line(message: str) -> str:
    return " ".join(str(message).split())


class OneLineParser(argparse.ArgumentParser):
    """argparse whose errors are one line, `error: <what>; see <prog> --help`, exit status 2."""

    def error(self, message: str):
        sys.stderr.write(f"error: {one_line(message)}; see {self.prog} --help\n")
        sys.exit(2)


def reports_errors(main):
    """Wrap a CLI's main(argv) so that a user error is one line on stderr and exit status 2."""

    @functools.wraps(main)
    def wrapped(argv=None) -> int:
        try:
            return main(argv)
        except KeyboardInterrupt:
            sys.stderr.write("interrupted\n")
            return 130
        except Exception as err:
            if not isinstance(err, user_errors()):
                raise
            sys.stderr.write(f"error: {one_line(err)}\n")
            return 2

    return wrapped


def _number(kind, text: str, test, what: str):
    try:
        value = kind(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not {'a whole number' if kind is int else 'a number'}") from None
    if isinstance(value, float) and not math.isfinite(value) or not test(value):
        raise argparse.ArgumentTypeError(f"{text} is not {what}")
    return value


def non_empty(text: str) -> str:
    """A value that must not be empty (an unset shell variable gives one)."""
    if not text.strip():
        raise argparse.ArgumentTypeError("is empty (an unset variable?): give a value")
    return text


def positive_int(text: str) -> int:
    return _number(int, text, lambda v: v >= 1, "a positive whole number")


def non_negative_int(text: str) -> int:
    return _number(int, text, lambda v: v >= 0, "a whole number >= 0")


def positive_float(text: str) -> float:
    return _number(float, text, lambda v: v > 0, "a positive number")


def non_negative_float(text: str) -> float:
    return _number(float, text, lambda v: v >= 0, "a number >= 0")
