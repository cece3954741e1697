"""`flightlab convert`: ULog -> MCAP (ROS 2) and MCAP (px4_msgs) -> ULog."""

from pathlib import Path
from typing import Annotated, Optional

import typer

from flightlab.cli.app import app, user_errors


@app.command()
@user_errors
def convert(
    source: Annotated[Path, typer.Argument(help="A .ulg, .ulg.gz or .mcap file.")],
    target: Annotated[Path, typer.Argument(help="The .mcap or .ulg file to write.")],
    profile: Annotated[Optional[str], typer.Option(
        help="foxglove: add the pose in ENU/FLU, map -> base_link transforms and the path (ULog -> MCAP).")] = None,
) -> None:
    """Convert a ULog to MCAP (every topic, schemas from the log's formats) or an MCAP to ULog."""
    from flightlab.convert import convert as run_convert

    for line in run_convert(source, target, profile).lines():
        typer.echo(line)
