"""Output of the command line that survives a closed stdout.

``zswarm run | head`` closes the pipe after ten lines; the next write raises
BrokenPipeError, and a launcher that let it propagate stopped every process and left an
empty run folder. Here a broken pipe is noted once: the stream is pointed at /dev/null
(so buffered text and later writes go nowhere instead of raising again) and the run
carries on to write its files.
"""

from __future__ import annotations

import os
import sys

import click


def _silence(err: bool) -> None:
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, (sys.stderr if err else sys.stdout).fileno())
    except (OSError, ValueError):
        pass
    finally:
        os.close(devnull)


def echo(message: str = "", err: bool = False, nl: bool = True) -> None:
    """click.echo, except that a closed stream swallows the text."""
    try:
        click.echo(message, err=err, nl=nl)
    except BrokenPipeError:
        _silence(err)


def write(text: str) -> None:
    """Raw text to stdout (a progress bar's carriage returns), flushed; a closed stdout swallows it."""
    try:
        sys.stdout.write(text)
        sys.stdout.flush()
    except BrokenPipeError:
        _silence(False)
