"""Experiments above the stages: trial planning and sweeps (plan.py), the runner (process pool or
Ray, runner.py), statistics (statistics.py), reports (report.py) and ``scanbot compare``
(compare.py)."""
