"""What every ``seeker`` command shares: the consoles, the exit statuses, the user-mistake guard and
the table cell format. Light on purpose: ``seeker --help`` imports it."""

from __future__ import annotations

import errno
import functools
import math

import typer
from rich.console import Console
from rich.markup import escape

out_console = Console()
err_console = Console(stderr=True)

EXIT_RUN_FAILED = 1
EXIT_USAGE = 2
EXIT_INTERRUPTED = 130
# Output failures the user fixes outside the program (free space, permissions): one line, exit 1.
OUTPUT_ERRNOS = (errno.ENOSPC, errno.EDQUOT, errno.EACCES, errno.EPERM, errno.EROFS, errno.ENOTDIR, errno.EEXIST, errno.EISDIR)


def _user_errors() -> tuple[type[BaseException], ...]:
    """The exceptions that mean a user mistake (imported when one is raised, not at start-up)."""
    from scenarios.check import UnreachableError
    from scenarios.loader import ScenarioError
    from scenarios.report_data import ReportError
    from scenarios.run_folder import RunFolderError
    from scenarios.summary import SummaryError
    from scenarios.sweep import SweepError
    from sim.arena.garage import StartPoseError
    from sim.layout import LayoutError
    from sim.render import RenderUnavailable

    return (ScenarioError, SweepError, ReportError, SummaryError, LayoutError, RunFolderError, UnreachableError,
            StartPoseError, RenderUnavailable, FileNotFoundError)


def guarded(fn):
    """Turn user mistakes into a one-line message and exit status 2 (no traceback), an output
    failure (disk full, permission denied) into one line and exit 1, Ctrl-C into exit 130."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        try:
            return fn(*args, **kwargs)
        except typer.Exit:
            raise
        except KeyboardInterrupt:
            err_console.print("interrupted", style="yellow")
            raise typer.Exit(EXIT_INTERRUPTED) from None
        except _user_errors() as e:
            msg = str(e).strip() or type(e).__name__
            lines = msg.splitlines()
            err_console.print(f"error: {lines[0]}", style="red", highlight=False, soft_wrap=True)
            for extra in lines[1:]:
                err_console.print(f"       {extra}", style="red", highlight=False, soft_wrap=True)
            raise typer.Exit(EXIT_USAGE) from None
        except OSError as e:
            if e.errno not in OUTPUT_ERRNOS:
                raise
            err_console.print(f"error: cannot write {e.filename or 'the output'}: {e.strerror}", style="red",
                              highlight=False, soft_wrap=True)
            raise typer.Exit(EXIT_RUN_FAILED) from None

    return wrapper


def fail(message: str, code: int = EXIT_USAGE) -> typer.Exit:
    """Print ``error: message`` to stderr; returns the ``typer.Exit`` to raise."""
    err_console.print(f"error: {message}", style="red", highlight=False, soft_wrap=True)
    return typer.Exit(code)


def fmt(v) -> str:
    """A table cell: floats to 4 significant digits, text escaped (a "[s]" in it is not rich markup)."""
    if isinstance(v, float):
        return "n/a" if not math.isfinite(v) else f"{v:.4g}"
    return "n/a" if v is None else escape(str(v))
