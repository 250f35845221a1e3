"""What every CLI shares: one-line errors with exit status 2, never a traceback, for
the errors a user can act on, and argument types that check their range at parse time."""

from __future__ import annotations

import argparse
import functools
import math
import sys



def user_errors() -> tuple[type[BaseException], ...]:
    """The errors whose message says what went wrong and what to do: printed as one line.

    Imported when an error is being reported, so that a CLI can choose MUJOCO_GL
    before anything imports MuJoCo."""
    from arm_mj.env.frames import RenderError
    from arm_mj.env.models import ModelError
    from arm_mj.run.checkpoint import CheckpointError
    from arm_mj.run.loop import RunMismatchError
    from arm_mj.run.rundir import RunDirectoryError

    return ModelError, CheckpointError, RunMismatchError, RunDirectoryError, RenderError, ValueError, OSError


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


def positive_int(text: str) -> int:
    return _number(int, text, lambda v: v >= 1, "a positive whole number")


def non_negative_int(text: str) -> int:
    return _number(int, text, lambda v: v >= 0, "a whole number >= 0")


def positive_float(text: str) -> float:
    return _number(float, text, lambda v: v > 0, "a positive number")
