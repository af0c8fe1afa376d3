"""Status lines for the phases that take a while without a progress bar of their own (a template
library built or reused, a PPF table trained, a hand-eye calibration computed), so that a user
never watches a silent terminal and knows what was computed and what was reused.

They go to stderr, through tqdm so that a progress bar drawn at the same time stays intact, and
from any process: an experiment's trials run in worker processes, which inherit the switch
(an environment variable, set by the CLI's ``--quiet``).
"""

from __future__ import annotations

import os
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

QUIET_ENV = "SCANBOT_QUIET"


def set_quiet(quiet: bool) -> None:
    """Silence (or not) the status lines of this process and of every process it starts."""
    if quiet:
        os.environ[QUIET_ENV] = "1"
    else:
        os.environ.pop(QUIET_ENV, None)


@contextmanager
def quiet_if(quiet: bool) -> Iterator[None]:
    """``set_quiet(quiet)`` for the block (a command), then the switch as it was."""
    before = os.environ.get(QUIET_ENV)
    set_quiet(quiet)
    try:
        yield
    finally:
        if before is None:
            os.environ.pop(QUIET_ENV, None)
        else:
            os.environ[QUIET_ENV] = before


_SAID: set[str] = set()


def status(message: str, *, once: bool = False) -> None:
    """One line on stderr, ``scanbot: <message>``, unless quiet. ``once``: not again in this
    process (an experiment's trials reuse the same cached table trial after trial)."""
    if os.environ.get(QUIET_ENV) or (once and message in _SAID):
        return
    _SAID.add(message)
    from tqdm import tqdm  # imported here: this module sits below everything else

    tqdm.write(f"scanbot: {message}", file=sys.stderr)


def shown_path(path: Path) -> str:
    """``path`` with the home directory written as ~ (cache paths are long)."""
    path = Path(path)
    try:
        return "~/" + str(path.relative_to(Path.home()))
    except ValueError:
        return str(path)
