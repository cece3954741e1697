"""The typer app and the conventions every command shares.

- Errors: a :class:`~flightlab.errors.FlightlabError`, a usage error or a write the file system
  refuses (a full disk, a quota, a read-only file system: :data:`~flightlab.errors.OS_FAULTS`)
  prints one line on stderr and exits 2 (:func:`user_errors`, :class:`OneLineErrors`); ``--debug``
  shows the traceback. A :class:`~flightlab.errors.FlightlabWarning` prints one line
  ``flightlab: warning: ...``, each distinct one once.
- Interrupts: SIGINT and SIGTERM raise :class:`~flightlab.errors.Interrupted` in the main thread,
  so every ``finally`` runs (partial outputs removed, worker processes stopped); the command
  prints ``flightlab: interrupted (SIGINT)`` and exits 130 (SIGTERM: 143).
- Options are validated before any work starts: number ranges with :func:`number`, values with a
  parser such as ``Window.parse`` through :func:`parsed_by`, outputs with :func:`check_output`.
- Output: ``--format text|json`` (and ``--json`` as its alias, :func:`chosen_format`); JSON is
  strict (:func:`echo_json`: ``null`` for NaN and infinity) and written whole or not at all
  (:func:`echo_whole`); progress goes to stderr only
  (:func:`progress_bar`), so stdout carries nothing but the requested output.

The exit codes are listed in docs/cli.md.
"""

import contextlib
import functools
import math
import os
import signal
import stat
import sys
import tempfile
import threading
import warnings
from collections.abc import Callable, Iterable, Iterator
from enum import Enum
from pathlib import Path
from typing import Annotated, Any, Optional

import typer
from typer.core import TyperCommand, TyperGroup

from flightlab.errors import (OS_FAULTS, ConfigError, FlightlabError, FlightlabWarning, Interrupted, OutputError,
                              check_interrupt, note_interrupt)

EXIT_OK, EXIT_THRESHOLD, EXIT_USER_ERROR = 0, 1, 2
"""Exit codes: success, a ``--fail-if`` threshold broken, a user error (see docs/cli.md)."""

DEBUG = {"on": False}


def _error_line(message: str) -> str:
    return f"flightlab: error: {message}"


class OneLineErrors(TyperGroup):
    """The command group: usage errors become one line on stderr and exit code 2; an interrupt
    one line and exit code 130 or 143 (:func:`stop_on_signals`); warnings one line each
    (:func:`one_line_warnings`)."""

    def main(self, *args: Any, standalone_mode: bool = True, **kwargs: Any) -> Any:
        if not standalone_mode:
            return super().main(*args, standalone_mode=False, **kwargs)
        with stop_on_signals(), one_line_warnings():
            try:
                code = super().main(*args, standalone_mode=False, **kwargs)
                check_interrupt()  # one swallowed where it was raised: the command ran on, but was interrupted
            except typer.TyperException as exc:
                context = getattr(exc, "ctx", None)
                hint = f" (see '{context.command_path} --help')" if context is not None else ""
                typer.echo(_error_line(exc.format_message() + hint), err=True)
                sys.exit(EXIT_USER_ERROR)
            except typer.Abort:
                typer.echo(_error_line("aborted"), err=True)
                sys.exit(EXIT_USER_ERROR)
            except Interrupted as exc:
                typer.echo(f"flightlab: interrupted ({signal.Signals(exc.signum).name})", err=True)
                sys.exit(exc.exit_code)
        sys.exit(code if isinstance(code, int) else EXIT_OK)


STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)


def _interrupt(signum: int, frame: Any) -> None:
    for number in STOP_SIGNALS:  # the unwinding that follows is not interrupted again
        signal.signal(number, signal.SIG_IGN)
    note_interrupt(signum)  # raised again at the next check should this one be swallowed
    raise Interrupted(signum)


@contextlib.contextmanager
def stop_on_signals() -> Iterator[None]:
    """Within the block, SIGINT and SIGTERM raise :class:`~flightlab.errors.Interrupted` (main thread only)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = {number: signal.signal(number, _interrupt) for number in STOP_SIGNALS}
    unraisable = sys.unraisablehook

    def quiet_interrupt(info: Any) -> None:
        """An interrupt Python swallowed (raised in a ctypes callback or a finaliser) is raised
        again at the next :func:`~flightlab.errors.check_interrupt`, not printed here."""
        if not isinstance(info.exc_value, Interrupted):
            unraisable(info)

    note_interrupt(None)
    sys.unraisablehook = quiet_interrupt
    try:
        yield
        check_interrupt()  # one Python swallowed after the block's last check
    finally:
        note_interrupt(None)  # nothing left for library calls after the block
        sys.unraisablehook = unraisable
        for number, handler in previous.items():
            signal.signal(number, handler)


@contextlib.contextmanager
def one_line_warnings() -> Iterator[None]:
    """Within the block, each distinct :class:`~flightlab.errors.FlightlabWarning` prints one line
    ``flightlab: warning: ...`` on stderr (other warnings as usual)."""
    said: set[str] = set()
    with warnings.catch_warnings():
        warnings.simplefilter("always", FlightlabWarning)  # said once by text, wherever it comes from
        shown = warnings.showwarning

        def show(message, category, filename, lineno, file=None, line=None):
            if not issubclass(category, FlightlabWarning):
                return shown(message, category, filename, lineno, file, line)
            if str(message) not in said:
                said.add(str(message))
                typer.echo(f"flightlab: warning: {message}", err=True)

        warnings.showwarning = show
        yield


class PlainUsage(TyperCommand):
    """A command whose usage line names arguments in capitals: ``LOG``, ``[FOLDER]``, ``LOGS...``."""

    def collect_usage_pieces(self, ctx: typer.Context) -> list[str]:
        pieces = [self.options_metavar] if self.options_metavar else []
        for param in self.get_params(ctx):
            if param.param_type_name != "argument":
                continue
            name = (param.metavar or param.name).upper()
            name = name if param.required else f"[{name}]"
            pieces.append(name + ("..." if param.nargs != 1 else ""))
        return pieces


class FlightlabApp(typer.Typer):
    """A Typer app whose commands use :class:`PlainUsage` by default."""

    def command(self, *args: Any, cls: type[TyperCommand] = PlainUsage, **kwargs: Any):
        return super().command(*args, cls=cls, **kwargs)


app = FlightlabApp(cls=OneLineErrors, add_completion=False, rich_markup_mode=None,
                   pretty_exceptions_enable=False,
                   help="Flight-log analysis for comparing quadrotor controllers (BS+SMC vs PD).")


class UlogReader(str, Enum):
    """ULog parser choice of the commands that read logs."""

    fast = "fast"
    pyulog = "pyulog"


ReaderOption = Annotated[UlogReader, typer.Option(
    "--reader", help="ULog parser: fast (falls back to pyulog on corrupt files) or pyulog.")]


def fail(message: str) -> None:
    """Print one error line and stop with exit code 2."""
    typer.echo(_error_line(message), err=True)
    raise typer.Exit(EXIT_USER_ERROR)


def user_errors(command):
    """Turn FlightlabError, and a write the file system refuses (:data:`~flightlab.errors.OS_FAULTS`,
    named by its file), into one line on stderr and exit code 2 (traceback with --debug)."""

    @functools.wraps(command)
    def wrapper(*args, **kwargs):
        try:
            return command(*args, **kwargs)
        except FlightlabError as exc:
            if DEBUG["on"]:
                raise
            fail(str(exc))
        except OSError as exc:
            if DEBUG["on"] or exc.errno not in OS_FAULTS:
                raise
            fail(str(OutputError.from_os_error(exc.filename, exc)))

    return wrapper


# ----- option validation (runs while the command line is parsed, before any work) -----

def parsed_by(parse: Callable[[str], Any]) -> Callable[[str], Any]:
    """A typer ``parser=`` from a function that raises ConfigError: the problem becomes a usage error."""

    @functools.wraps(parse)
    def parser(text: str) -> Any:
        if not isinstance(text, str):  # a default that is already parsed
            return text
        try:
            return parse(text)
        except ConfigError as exc:
            raise typer.BadParameter(exc.problem) from None

    return parser


def number(low: float | None = None, high: float | None = None, *, low_open: bool = False) -> Callable[[Any], Any]:
    """A typer ``callback=`` that accepts only finite numbers in [low, high] (``(low, high]`` if ``low_open``).

    ``None`` (an option left out) passes; so does each item of a repeated option.
    """

    def callback(value: Any) -> Any:
        for item in value if isinstance(value, (list, tuple)) else [value]:
            if item is None:
                continue
            if not math.isfinite(item):
                raise typer.BadParameter(f"{item} is not a finite number")
            if low is not None and (item <= low if low_open else item < low):
                raise typer.BadParameter(f"{item:g} must be {'above' if low_open else 'at least'} {low:g}")
            if high is not None and item > high:
                raise typer.BadParameter(f"{item:g} must be at most {high:g}")
        return value

    return callback


def cache_folder(enabled: bool) -> Path | None:
    """The cache folder (``$FLIGHTLAB_CACHE``, ...), or None: caching switched off, or a folder that
    cannot be written (said on stderr; the command then runs without a cache)."""
    if not enabled:
        return None
    from flightlab.io.cache import default_cache_dir

    folder = default_cache_dir()
    try:
        folder.mkdir(parents=True, exist_ok=True)
        _probe_write(folder)
    except OSError as exc:
        typer.echo(f"flightlab: warning: cache folder {folder} cannot be written ({exc.strerror or exc}); "
                   "running without a cache", err=True)
        return None
    return folder


def _probe_write(folder: Path) -> None:
    """Create and remove a file in ``folder``; raises OSError if it cannot be written."""
    fd, probe = tempfile.mkstemp(prefix=".flightlab-probe.", dir=folder)
    os.close(fd)
    os.unlink(probe)


def check_output(target: str | Path, *, inputs: Iterable[str | Path] = (), suffixes: Iterable[str] = (),
                 folder: bool = False) -> Path:
    """Check that ``target`` can be written, before the work that produces it starts.

    Parameters
    ----------
    target : str or Path
        The output file (or folder with ``folder=True``).
    inputs : iterable of path
        Files the command reads; the output must not be one of them.
    suffixes : iterable of str
        Accepted suffixes (e.g. ``.png``), empty for any.
    folder : bool
        ``target`` is a folder that will receive files.

    Returns
    -------
    Path
        ``target``.

    Raises
    ------
    ConfigError
        The output is an input, an existing folder (or file, for ``folder``), has an unsupported
        suffix, or its folder cannot be created or written to.
    """
    target = Path(target)
    suffixes = tuple(suffixes)
    if suffixes and target.suffix.lower() not in suffixes:
        raise ConfigError(target, f"unsupported output type (use {', '.join(suffixes)})")
    for source in inputs:
        if target.exists() and Path(source).exists() and os.path.samefile(target, source):
            raise ConfigError(target, "the output would overwrite an input file")
    if folder and target.exists() and not target.is_dir():
        raise ConfigError(target, "exists and is not a folder")
    if not folder and target.is_dir():
        raise ConfigError(target, "is a folder; name an output file")
    if not folder and target.exists() and not target.is_file():
        raise ConfigError(target, "exists and is not a regular file")
    existing = target if folder and target.is_dir() else target.parent
    while not existing.exists():
        existing = existing.parent
    if not existing.is_dir():
        raise ConfigError(target, f"cannot create the output folder ({existing} is not a folder)")
    try:
        _probe_write(existing)
    except OSError as exc:
        raise ConfigError(target, f"cannot write to {existing} ({exc.strerror})") from None
    return target


# ----- output -----

class TextOrJson(str, Enum):
    """``--format`` of commands with a readable and a machine output."""

    text = "text"
    json = "json"


JsonAlias = Annotated[bool, typer.Option("--json", help="Same as --format json.")]

MappingOption = Annotated[Optional[Path], typer.Option(
    help="MCAP channel mapping (TOML); default: flightlab-mapping.toml beside each log.")]
"""The ``--mapping`` option of every command that reads logs."""


def chosen_format(fmt: Enum, as_json: bool) -> str:
    """The output format from ``--format`` and its alias ``--json`` (usage error if they disagree)."""
    if as_json and fmt.value not in ("text", "json"):
        raise typer.BadParameter(f"--json contradicts --format {fmt.value}")
    return "json" if as_json else fmt.value


def strict_json(value: Any) -> Any:
    """``value`` with NaN and infinities as None and numpy scalars and arrays as Python values."""
    if isinstance(value, dict):
        return {str(k): strict_json(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [strict_json(v) for v in value]
    if hasattr(value, "tolist"):  # numpy scalar or array
        return strict_json(value.tolist())
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, (str, int, float, bool)) or value is None:
        return value
    return str(value)


def echo_json(value: Any) -> None:
    """Print ``value`` as standard JSON (RFC 8259: no NaN or Infinity tokens) on stdout, whole or not at all."""
    import json

    echo_whole(json.dumps(strict_json(value), indent=2, allow_nan=False) + "\n")


def echo_whole(text: str) -> None:
    """Write ``text`` to stdout in one piece: SIGINT and SIGTERM wait until it is written, and a
    write the file system refuses (stdout redirected to a full disk) cuts a regular file back to
    its size before and raises :class:`~flightlab.errors.OutputError` naming it.
    """
    stream = sys.stdout
    try:
        fd = stream.fileno()
    except (AttributeError, OSError, ValueError):  # not a file (a test runner's buffer)
        typer.echo(text, nl=False)
        return
    stream.flush()
    data = memoryview(text.encode(getattr(stream, "encoding", None) or "utf-8"))
    status = os.fstat(fd)
    regular = stat.S_ISREG(status.st_mode)
    masked = threading.current_thread() is threading.main_thread()
    if masked:
        previous = signal.pthread_sigmask(signal.SIG_BLOCK, STOP_SIGNALS)
    try:
        while data:
            data = data[os.write(fd, data):]
    except OSError as exc:
        if regular:
            os.ftruncate(fd, status.st_size)
        if exc.errno not in OS_FAULTS:
            raise
        raise OutputError.from_os_error(_path_of(fd) if regular else "stdout", exc) from exc
    finally:
        if masked:
            signal.pthread_sigmask(signal.SIG_SETMASK, previous)


def _path_of(fd: int) -> str:
    """The path of an open file (Linux), else ``stdout``."""
    try:
        return os.readlink(f"/proc/self/fd/{fd}")
    except OSError:
        return "stdout"


def progress_bar(counts: bool = False):
    """A transient rich progress display on stderr (shown only when stderr is a terminal);
    ``counts``: with done/total after the bar."""
    from rich.console import Console
    from rich.progress import MofNCompleteColumn, Progress

    console = Console(stderr=True)
    columns = (*Progress.get_default_columns(), MofNCompleteColumn()) if counts else ()
    return Progress(*columns, console=console, transient=True, disable=not console.is_terminal)


@app.callback()
def main(debug: Annotated[bool, typer.Option(help="Show tracebacks for errors.")] = False) -> None:
    """flightlab: compare controllers across real and simulated flights."""
    DEBUG["on"] = debug
