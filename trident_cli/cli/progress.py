"""Progress on stderr while a run goes, and the test-only hold of a run at its progress reports."""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path


class _TestHold:
    """Test-only: hold a run at its progress reports until the test that started it releases it.

    Set by the environment variable :data:`TEST_HOLD_ENV` (unset, which is every normal use, this costs one
    ``is None`` test per progress report).  Its value is a folder.  At its n-th progress report (n = 1, 2, ...:
    a safe point, between two chunks, cycles or planning iterations, where ``cancel`` is read next) the run
    writes ``<folder>/held-<n>`` with the report's ``done total stage``, then waits until ``<folder>/go-<n>``
    exists: if that file says ``hold`` it holds again at the next report, else it runs on without holding.
    The subprocess tests use it to act (send a signal, close a viewer, look at a viewer's state) while the run
    is provably under way, instead of guessing how long it takes (tests/cli_helpers.py, ``Hold``).
    """

    def __init__(self, folder: str) -> None:
        self.folder = Path(folder)
        self.n = 0

    def __call__(self, done: int, total: int, stage: str | None) -> None:
        global _test_hold
        self.n += 1
        held = self.folder / f"held-{self.n}"
        tmp = held.with_name(f".{held.name}.tmp")
        tmp.write_text(f"{done} {total} {stage or ''}".strip() + "\n")
        os.replace(tmp, held)  # the test never reads half a line
        go = self.folder / f"go-{self.n}"
        while not go.exists():
            time.sleep(0.005)
        if go.read_text().strip() != "hold":
            _test_hold = None


#: The environment variable of :class:`_TestHold` (read here, once, and nowhere else).
TEST_HOLD_ENV = "TRIDENT_TEST_HOLD"
_test_hold = _TestHold(os.environ[TEST_HOLD_ENV]) if os.environ.get(TEST_HOLD_ENV) else None


class Progress:
    """A progress bar on stderr that appears only when a run lasts longer than about a second."""

    def __init__(self, enabled: bool, label: str) -> None:
        self.enabled = enabled and sys.stderr.isatty()
        self.label = label
        self.t0 = time.perf_counter()
        self.bar = None
        self.task = None

    def __call__(self, done: int, total: int, stage: str | None = None) -> None:
        """Progress ``done`` of ``total`` (cycles, or iterations of a named ``stage``)."""
        if _test_hold is not None:
            _test_hold(done, total, stage)
        if not self.enabled:
            return
        if self.bar is None:
            if time.perf_counter() - self.t0 < 1.0:
                return
            from rich.console import Console
            from rich.progress import BarColumn, MofNCompleteColumn, Progress, TimeRemainingColumn

            self.bar = Progress(
                "[progress.description]{task.description}",
                BarColumn(),
                MofNCompleteColumn(),
                TimeRemainingColumn(),
                console=Console(stderr=True),
                transient=True,
            )
            self.bar.start()
            self.task = self.bar.add_task(self.label, total=total)
        desc = self.label if stage is None else f"{self.label}: {stage}"
        self.bar.update(self.task, completed=done, total=total, description=desc)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.stop()


class PointsProgress(Progress):
    """The sweep's bar: points done, points per second (of this run's computing) and the time left."""

    def __call__(self, done: int, total: int, stage: str | None = None) -> None:
        if _test_hold is not None:
            _test_hold(done, total, stage)
        if not self.enabled:
            return
        if self.bar is None:
            from rich.console import Console
            from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

            self.first = done  # reused points come first: not part of the rate
            self.bar = Progress(
                "[progress.description]{task.description}",
                BarColumn(),
                MofNCompleteColumn(),
                TextColumn("{task.fields[rate]}"),
                TimeRemainingColumn(),
                console=Console(stderr=True),
                transient=True,
            )
            self.bar.start()
            self.task = self.bar.add_task(self.label, total=total, rate="")
        dt = time.perf_counter() - self.t0
        rate = f"{(done - self.first) / dt:,.0f} points/s" if dt > 0 and done > self.first else ""
        self.bar.update(self.task, completed=done, total=total, rate=rate)
