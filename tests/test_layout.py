"""The layout rules of DESIGN.md hold: no import cycle, imports only down the layers, small
modules (scripts/check/check_layout.py, also run by make lint)."""

import textwrap

from scripts.check import check_layout


def test_scanbot_has_no_cycle_no_upward_import_and_no_long_module():
    assert check_layout.problems() == []


def test_the_checker_sees_a_function_level_cycle_and_an_upward_import(tmp_path, monkeypatch):
    pkg = tmp_path / "scanbot"
    (pkg / "estimators").mkdir(parents=True)
    (pkg / "stages").mkdir()
    for init in (pkg / "__init__.py", pkg / "estimators" / "__init__.py", pkg / "stages" / "__init__.py"):
        init.write_text("")
    (pkg / "estimators" / "pca.py").write_text(
        textwrap.dedent(
            """
            def late():
                from scanbot.stages.estimate import run  # hidden in a function
            """
        )
    )
    (pkg / "stages" / "estimate.py").write_text("from scanbot.estimators import pca\n" + "x = 1\n" * 401)
    monkeypatch.setattr(check_layout, "ROOT", pkg)
    found = check_layout.problems()
    assert any(p.startswith("import cycle:") and "scanbot.estimators.pca" in p for p in found)
    assert "scanbot.estimators.pca imports scanbot.stages.estimate, a layer above it (see LAYERS)" in found
    assert any("estimate.py has 402 lines" in p for p in found)
