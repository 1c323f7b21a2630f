"""Timing: a warm-up then the median of repeats; the rows of performance.csv."""
from __future__ import annotations

import math
import os
import statistics
import time
from dataclasses import dataclass
from collections.abc import Callable


@dataclass
class Measurement:
    seconds: list  # wall time of each timed call
    cpu_seconds: list  # process CPU time of each call (threads summed)
    result: object = None  # what the last call returned

    @property
    def median(self) -> float:
        return float(statistics.median(self.seconds))

    @property
    def spread(self) -> float:
        """(max - min) / median of the repeats: how noisy the measurement was."""
        return float((max(self.seconds) - min(self.seconds)) / self.median) if self.median else 0.0

    @property
    def repeats(self) -> int:
        return len(self.seconds)


def measure(fn: Callable[[], object], repeats: int = 3, warmup: int = 1) -> Measurement:
    """Call ``fn`` ``warmup`` times untimed, then ``repeats`` times timed."""
    for _ in range(warmup):
        fn()
    wall, cpu, result = [], [], None
    for _ in range(repeats):
        c0, t0 = time.process_time(), time.perf_counter()
        result = fn()
        wall.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    return Measurement(wall, cpu, result)


def measure_kernel(fn: Callable[[], object], repeats: int = 5, min_seconds: float = 0.1
                   ) -> Measurement:
    """Per-call time of a short kernel: each repeat runs it in a loop of >= ``min_seconds``."""
    fn()
    t0 = time.perf_counter()
    fn()
    once = max(time.perf_counter() - t0, 1e-7)
    loops = max(1, int(math.ceil(min_seconds / once)))
    wall, cpu = [], []
    for _ in range(repeats):
        c0, t0 = time.process_time(), time.perf_counter()
        for _ in range(loops):
            fn()
        wall.append((time.perf_counter() - t0) / loops)
        cpu.append((time.process_time() - c0) / loops)
    return Measurement(wall, cpu)


def load_average() -> float:
    try:
        return float(os.getloadavg()[0])
    except OSError:
        return float("nan")


class Recorder:
    """Rows of performance.csv, each stamped with the load average when it was recorded."""

    def __init__(self, log: Callable[[str], None] | None = None):
        self.rows: list[dict] = []
        self.log = log or (lambda message: None)

    def add(self, stage, variant, size_name, size, metric, value, unit, repeats=1, spread=None,
            note=""):
        row = {"stage": stage, "variant": variant, "size_name": size_name,
               "size": "" if size is None else size, "metric": metric,
               "value": float("nan") if value is None else float(value), "unit": unit,
               "repeats": int(repeats), "spread": "" if spread is None else round(float(spread), 4),
               "load": round(load_average(), 2), "note": note}
        self.rows.append(row)
        return row

    def timing(self, stage, variant, size_name, size, m: Measurement, note="", work=None,
               work_unit=None):
        """A 'seconds' row (median call) and, with ``work``, a throughput row (work / s)."""
        self.add(stage, variant, size_name, size, "seconds", m.median, "s", m.repeats, m.spread,
                 note)
        if work is not None:
            self.add(stage, variant, size_name, size, f"{work_unit}_per_s", work / m.median,
                     f"{work_unit}/s", m.repeats, m.spread, note)
        self.log(f"  {stage:15s} {variant:18s} {size_name}={size}: {m.median:.4g} s "
                 f"(spread {m.spread:.0%}, load {load_average():.2f})")

    def find(self, stage, metric, variant=None, size=None) -> list[dict]:
        return [r for r in self.rows if r["stage"] == stage and r["metric"] == metric
                and (variant is None or r["variant"] == variant)
                and (size is None or r["size"] == size)]

