"""One pending re-evaluation timer in Snakemake's job scheduler, not one per pass.

Snakemake 9's scheduler (``snakemake.scheduling.job_scheduler.JobScheduler``) ends every pass of
its loop, while the job rate limiter is on (``--max-jobs-per-timespan``, default 100/1s), by
starting a ``threading.Timer`` that wakes the loop again one timespan later. The loop is also
woken by every finished job, and each of those passes starts a timer of its own: none is ever
cancelled, so after n finished jobs n timer chains wake the loop every second each. On
kapture-localization's tutorial sample (41 jobs) that was 4,378 passes, 4,380 threads and
asyncio loops in a 210 s run, and 9 of the 60 CPU seconds of the whole run went to the main
process.

:func:`coalesce_reevaluations` keeps at most one such timer per scheduler, the earliest one
asked for: a pass that asks for a wake-up later than the pending one adds none, one that asks
for an earlier wake-up replaces it. The loop is still woken within a timespan of every pass,
so a rate-limited run goes on as before, and by every finished job as before. The timers are
daemon threads, so that the process does not wait for a last one at its exit.

This module lives in workflow/lib, beside the rules and outside the library: it patches a
method of Snakemake's own class. It leaves Snakemake untouched where that method is not
there (another Snakemake version).
"""
from __future__ import annotations

import threading
import time

MARK = "_locbench_coalesced"


def coalesce_reevaluations() -> bool:
    """Install the coalescing timer; True if installed now, False if absent or installed."""
    try:
        from snakemake.scheduling import job_scheduler
    except ImportError:
        return False
    scheduler = getattr(job_scheduler, "JobScheduler", None)
    original = getattr(scheduler, "_schedule_reevalutation", None)
    if original is None or getattr(original, MARK, False):
        return False

    def _schedule_reevalutation(self, delay) -> None:
        lock = self.__dict__.setdefault("_locbench_timer_lock", threading.Lock())
        due = time.monotonic() + delay
        with lock:
            pending = self.__dict__.get("_locbench_timer")
            if pending is not None and pending[1] <= due:
                return  # the loop is woken earlier anyway
            if pending is not None:
                pending[0].cancel()

            def wake():
                with lock:
                    if self.__dict__.get("_locbench_timer", (None,))[0] is timer:
                        self._locbench_timer = None
                self._open_jobs.release()

            timer = threading.Timer(delay, wake)
            timer.daemon = True
            self._locbench_timer = (timer, due)
            timer.start()

    setattr(_schedule_reevalutation, MARK, True)
    scheduler._schedule_reevalutation = _schedule_reevalutation
    return True
