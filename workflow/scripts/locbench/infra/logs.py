"""Logging for rule scripts: one log file per job, and the threads a job is given."""
from __future__ import annotations

import logging
import os
import sys


def setup(log_path: str | None, threads: int = 1) -> logging.Logger:
    """Log to the job's log file (and stderr), and use exactly ``threads`` compute threads."""
    handlers = [logging.StreamHandler(sys.stderr)]
    if log_path:
        os.makedirs(os.path.dirname(log_path) or ".", exist_ok=True)
        handlers.append(logging.FileHandler(log_path, mode="w"))
    logging.basicConfig(level=logging.INFO, handlers=handlers, force=True,
                        format="%(asctime)s %(levelname)s %(message)s")
    set_threads(threads)
    logger = logging.getLogger("locbench")

    def log_uncaught(kind, error, traceback):
        # The job's log says why it failed: the message on stderr and in the log, the
        # traceback (for a developer) in the log only.
        logger.error("%s: %s", kind.__name__, error)
        if log_path:
            with open(log_path, "a") as out:
                import traceback as tb
                out.write("".join(tb.format_exception(kind, error, traceback)))

    sys.excepthook = log_uncaught
    return logger


def set_threads(threads: int) -> None:
    """Cap torch and OpenCV at ``threads`` if the job uses them (BLAS reads OMP_NUM_THREADS).

    Only libraries already imported are touched: importing torch costs seconds, which would
    dominate the many small jobs (Task 1, tables) that never use it.
    """
    threads = max(1, int(threads))
    if "torch" in sys.modules:
        sys.modules["torch"].set_num_threads(threads)
    if "cv2" in sys.modules:
        sys.modules["cv2"].setNumThreads(threads)


class Progress:
    """Log how far a long loop is, about ten times over its length.

    Call it with no argument after each item, or as ``progress(done, total)`` with absolute
    counts (the library's loops report that way).
    """

    def __init__(self, logger: logging.Logger, total: int, what: str, every: int | None = None):
        self.logger, self.total, self.what = logger, total, what
        self.every = every or max(1, total // 10)
        self.done = 0
        self._last_logged = 0

    def __call__(self, done: int | None = None, total: int | None = None) -> None:
        self.done = self.done + 1 if done is None else int(done)
        if total is not None:
            self.total = int(total)
        if self.done - self._last_logged >= self.every or self.done == self.total:
            self._last_logged = self.done
            self.logger.info("%s: %d / %d", self.what, self.done, self.total)
