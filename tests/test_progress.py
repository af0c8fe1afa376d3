"""Status lines: on stderr, silenced by --quiet (also in processes started meanwhile), once-only
lines said once a process."""

import os
import subprocess
import sys

from scanbot import progress
from scanbot.cli import main


def test_status_goes_to_stderr_and_once_means_once(status_lines, capsys):
    progress.status("templates: reused", once=True)
    progress.status("templates: reused", once=True)
    progress.status("calibration: computing")
    progress.status("calibration: computing")
    captured = capsys.readouterr()
    assert captured.out == ""
    assert captured.err.splitlines() == [
        "scanbot: templates: reused",
        "scanbot: calibration: computing",
        "scanbot: calibration: computing",
    ]


def test_quiet_silences_this_process_and_its_children_for_the_block_only(status_lines, capsys):
    with progress.quiet_if(True):
        progress.status("hidden")
        child = subprocess.run(
            [sys.executable, "-c", "from scanbot.progress import status; status('from a child')"],
            capture_output=True,
            text=True,
            check=True,
        )
    assert child.stderr == "" and capsys.readouterr().err == ""
    assert progress.QUIET_ENV not in os.environ  # restored
    progress.status("shown")
    assert capsys.readouterr().err == "scanbot: shown\n"
    child = subprocess.run(
        [sys.executable, "-c", "from scanbot.progress import status; status('from a child')"],
        capture_output=True,
        text=True,
        check=True,
    )
    assert child.stderr == "scanbot: from a child\n"


def test_a_quiet_command_leaves_the_switch_as_it_was(status_lines, tmp_path, capsys):
    # a command that fails at once, after the switch was set
    assert main(["run", str(tmp_path / "missing.yaml"), "--out", str(tmp_path / "o"), "--quiet"]) == 2
    assert progress.QUIET_ENV not in os.environ
    assert "does not exist" in capsys.readouterr().err


def test_shown_path_writes_home_as_tilde(tmp_path, monkeypatch):
    monkeypatch.setenv("HOME", str(tmp_path))
    assert progress.shown_path(tmp_path / ".cache" / "x.npz") == "~/.cache/x.npz"
    assert progress.shown_path("/elsewhere/x") == "/elsewhere/x"
