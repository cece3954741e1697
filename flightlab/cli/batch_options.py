"""The options of the commands that run a batch of logs (``analyse``, ``report``), declared once,
and the one :class:`~flightlab.analysis.task.TaskSettings` they build.

A command lists the options it takes with these aliases (and :data:`~flightlab.cli.app.MappingOption`,
:data:`~flightlab.cli.app.ReaderOption`), then calls :func:`batch_settings` with its context:
the settings come from the parsed options by name, so no command copies them by hand.
"""

from enum import Enum
from pathlib import Path
from typing import Annotated, Optional

import typer

from flightlab.analysis.window import Window
from flightlab.cli.app import check_output, cache_folder, parsed_by
from flightlab.errors import ConfigError


class EngineName(str, Enum):
    """``--engine``: where the per-log tasks run."""

    local = "local"
    dask = "dask"


ManifestOption = Annotated[Optional[Path], typer.Option(help="CSV (file,label) or TOML [labels] file.")]
WindowOption = Annotated[Window, typer.Option(parser=parsed_by(Window.parse), metavar="WINDOW",
                                              help="whole, reference or START:END [s].")]
CacheOption = Annotated[bool, typer.Option(
    help="Use the cache of parses and replays ($FLIGHTLAB_CACHE, else ~/.cache/flightlab).")]
JobsOption = Annotated[Optional[int], typer.Option(
    min=1, help="Worker processes on this machine (default: CPUs; 1 runs in this process); with --engine dask "
                "and no --scheduler, the LocalCluster's workers.")]
WorkersOption = Annotated[Optional[int], typer.Option(min=1, help="Deprecated alias of --jobs.")]
EngineOption = Annotated[EngineName, typer.Option(
    "--engine", help="local: a process pool here; dask: a Dask cluster (a LocalCluster, or --scheduler; "
                     "needs the dask extra).")]
SchedulerOption = Annotated[Optional[str], typer.Option(
    help="Dask scheduler address (tcp://host:8786) to run on instead of a LocalCluster (--engine dask).")]
DatasetOption = Annotated[Optional[str], typer.Option(
    "--out-dataset", metavar="DIR_OR_URL",
    help="Parquet run dataset (one row per run, partitioned by group); rows of unchanged logs are reused.")]
VerifyOption = Annotated[bool, typer.Option(
    "--verify", help="Download and hash every remote object instead of trusting the source index.")]

FOLDER_ONLY = ("manifest", "jobs", "workers", "engine", "scheduler", "out_dataset", "verify", "mode", "pages")
"""Options (by parameter name) that apply to a batch of logs only; given for one log, they are an error."""

ONE_LOG_ONLY = ("controller",)
"""Options (by parameter name) that apply to one log only; given for a batch, they are an error."""


def given(ctx: typer.Context, name: str) -> bool:
    """Whether the option ``name`` was given (on the command line or through its environment variable)."""
    source = ctx.get_parameter_source(name)
    return source is not None and source.name in ("COMMANDLINE", "ENVIRONMENT")


def option_name(ctx: typer.Context, name: str) -> str:
    """The long flag of the parameter ``name`` (``out_dataset`` -> ``--out-dataset``)."""
    param = next(p for p in ctx.command.params if p.name == name)
    return max(param.opts, key=len)


def reject_options(ctx: typer.Context, one_log: bool) -> None:
    """Raise ConfigError for the first option given that does not apply: a :data:`FOLDER_ONLY` one
    for one log, a :data:`ONE_LOG_ONLY` one for a batch of logs."""
    for name in FOLDER_ONLY if one_log else ONE_LOG_ONLY:
        if name in ctx.params and given(ctx, name):
            where = "a folder, not to one log" if one_log else "one log, not to a folder"
            raise ConfigError(None, f"{option_name(ctx, name)} applies to {where}")


def jobs_of(ctx: typer.Context) -> int | None:
    """``--jobs``, or its deprecated alias ``--workers`` (with a warning on stderr)."""
    jobs, workers = ctx.params["jobs"], ctx.params.get("workers")
    if workers is None:
        return jobs
    typer.echo("flightlab: warning: --workers is deprecated; use --jobs", err=True)
    if jobs is not None and jobs != workers:
        raise ConfigError(None, f"--workers {workers} contradicts --jobs {jobs} (--workers is an alias of --jobs)")
    return workers


def check_dataset(target: str | None) -> str | None:
    """``--out-dataset``: a local folder is checked like any output (:func:`check_output`) before the work."""
    if target is not None and "://" not in target:
        check_output(target, folder=True)
    return target


def batch_settings(ctx: typer.Context):
    """The settings of a batch from the command's options (every option above that the command takes),
    checked before any work: the engine (and its extra), the run dataset's folder, the cache folder.

    Returns
    -------
    TaskSettings

    Raises
    ------
    ConfigError
        An invalid combination (``--scheduler`` without ``--engine dask``, ``--engine dask``
        without the dask extra, ``--workers`` against ``--jobs``) or an output that cannot be written.
    """
    from flightlab.analysis.task import TaskSettings, settings_with

    options = {name: getattr(value, "value", value) for name, value in ctx.params.items()}  # enums as their values
    settings = TaskSettings(
        window=options["window"], mapping=options.get("mapping"), reader=options.get("reader", "fast"),
        engine=options.get("engine", EngineName.local.value), jobs=jobs_of(ctx), scheduler=options.get("scheduler"),
        dataset=check_dataset(options.get("out_dataset")), verify=options.get("verify", False))
    return settings_with(settings, cache_dir=cache_folder(options["cache"]))
