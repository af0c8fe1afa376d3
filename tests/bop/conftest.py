"""A real run of the small scenario, exported once for the BOP tests."""

from __future__ import annotations

import pytest

from scanbot.cli import main
from tests.test_cli import SMALL_RUN, write_scenario


@pytest.fixture(scope="package")
def exported(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("bop")
    run = tmp / "run"
    assert main(["run", str(write_scenario(tmp, SMALL_RUN)), "--out", str(run), "--quiet"]) == 0
    assert main(["export-bop", str(run), "--out", str(tmp / "bop"), "--dataset", "tiny"]) == 0
    return run, tmp / "bop"
