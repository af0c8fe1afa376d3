"""Heavy libraries imported on first use (scanbot/lazy.py), each test in a fresh interpreter:
the modules a process has imported cannot be unimported."""

import subprocess
import sys
import textwrap


def fresh(code: str) -> str:
    result = subprocess.run(
        [sys.executable, "-c", textwrap.dedent(code)], capture_output=True, text=True, timeout=120
    )
    assert result.returncode == 0, result.stderr
    return result.stdout.strip()


def test_importing_the_commands_imports_neither_open3d_nor_rerun():
    out = fresh(
        """
        import sys
        import scanbot.cli, scanbot.commands
        print(sorted(m for m in ("open3d", "rerun", "dash", "plotly") if m in sys.modules))
        """
    )
    assert out == "[]"


def test_open3d_is_imported_without_plotly_and_its_helpers_still_work():
    out = fresh(
        """
        import sys
        import numpy as np
        from scanbot.lazy import import_open3d, lazy_module
        o3d = lazy_module("open3d")
        cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.eye(3)))
        print(len(cloud.points), "dash" in sys.modules, "plotly" in sys.modules)
        import open3d.visualization as vis
        print(vis.draw_plotly.__module__)  # a stand-in's
        figure = vis.get_plotly_fig([cloud])  # the real helper, imported now
        print(type(figure).__name__, len(figure.data), "dash" in sys.modules)
        # importing the real module set its name on the package over the function open3d took
        # from it; the package's names are the real functions again
        print(vis.draw_plotly.__module__, vis.get_plotly_fig.__module__)
        print(len(vis.get_plotly_fig([cloud]).data), import_open3d() is sys.modules["open3d"])
        """
    )
    assert out.splitlines() == [
        "3 False False",
        "scanbot.lazy",
        "Figure 1 True",
        "open3d.visualization.draw_plotly open3d.visualization.draw_plotly",
        "1 True",
    ]


def test_open3d_imported_first_by_someone_else_is_left_alone():
    out = fresh(
        """
        import sys
        import open3d
        from scanbot.lazy import PLOTLY_HELPERS, import_open3d
        print(import_open3d() is open3d, type(sys.modules[PLOTLY_HELPERS]).__name__)
        """
    )
    assert out == "True module"
