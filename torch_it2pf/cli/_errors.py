"""How every console script reports a failure: one ``error: ...`` line and exit status 2."""

import sys
from typing import NoReturn

__all__ = ["fail", "one_line"]


def one_line(err: BaseException) -> str:
    """The message of ``err`` on one line (TorchScript errors end with the Python one)."""
    lines = [line.strip() for line in str(err).splitlines() if line.strip()]
    return lines[-1] if lines else type(err).__name__


def fail(err: BaseException) -> NoReturn:
    """Prints ``err`` as one ``error: ...`` line and exits with status 2."""
    print(f"error: {one_line(err)}", file=sys.stderr)
    raise SystemExit(2)
