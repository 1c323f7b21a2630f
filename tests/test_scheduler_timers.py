"""workflow/lib/scheduler_timers.py: one pending re-evaluation timer per Snakemake scheduler."""
import threading
import time

from scheduler_timers import MARK, coalesce_reevaluations
from snakemake.scheduling.job_scheduler import JobScheduler


class FakeScheduler:
    """What the patched method reads of a JobScheduler: the semaphore its loop waits on."""

    def __init__(self):
        self._open_jobs = threading.Semaphore(0)

    def wake_ups(self, within: float) -> int:
        count, end = 0, time.monotonic() + within
        while self._open_jobs.acquire(timeout=max(0.0, end - time.monotonic())):
            count += 1
        return count


def test_the_patch_is_installed_once_on_snakemakes_scheduler():
    coalesce_reevaluations()
    assert getattr(JobScheduler._schedule_reevalutation, MARK, False)
    assert coalesce_reevaluations() is False  # already there: nothing wrapped twice


def test_many_passes_leave_one_timer_that_wakes_the_loop_once():
    coalesce_reevaluations()
    scheduler = FakeScheduler()
    threads = threading.active_count()
    for _ in range(50):  # 50 passes of the loop, each asking for a wake-up in 0.2 s
        JobScheduler._schedule_reevalutation(scheduler, 0.2)
    assert threading.active_count() <= threads + 1
    assert scheduler.wake_ups(within=0.6) == 1
    # After it fired, the next pass gets a timer again: the loop is never left without one.
    JobScheduler._schedule_reevalutation(scheduler, 0.05)
    assert scheduler.wake_ups(within=0.4) == 1


def test_an_earlier_wake_up_replaces_a_later_one():
    coalesce_reevaluations()
    scheduler = FakeScheduler()
    JobScheduler._schedule_reevalutation(scheduler, 10.0)  # queue input waits 10 s
    start = time.monotonic()
    JobScheduler._schedule_reevalutation(scheduler, 0.05)  # the rate limiter's timespan
    assert scheduler.wake_ups(within=0.5) == 1
    assert time.monotonic() - start < 5
    timer = scheduler.__dict__.get("_locbench_timer")
    assert timer is None  # the 10 s one was cancelled, not left to wake the loop later


def test_the_timers_do_not_hold_the_process_at_exit():
    coalesce_reevaluations()
    scheduler = FakeScheduler()
    JobScheduler._schedule_reevalutation(scheduler, 5.0)
    timer = scheduler._locbench_timer[0]
    assert timer.daemon
    timer.cancel()
