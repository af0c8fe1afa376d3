"""Wall-clock stage timings of a run (results.json's "timings"), for benchmarks and users."""

from __future__ import annotations

import time
from collections.abc import Iterator
from contextlib import contextmanager


class Timings(dict):
    """Seconds per named stage; ``measure`` adds the time spent in its block to the key."""

    @contextmanager
    def measure(self, key: str) -> Iterator[None]:
        t0 = time.perf_counter()
        try:
            yield
        finally:
            self[key] = self.get(key, 0.0) + time.perf_counter() - t0
