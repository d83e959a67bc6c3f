"""One voice for a running command: its lines, a heartbeat while it is silent, a progress bar.

:class:`Progress` never leaves the user in silence: :meth:`say` prints a line; when nothing
was said for :data:`Progress.EVERY_S` a line says what is going on (``stage``: a text or a
callable giving one) and for how long. Once the first result arrives (:meth:`__call__`, the
coordinator's ``progress``) a tqdm bar takes over, redrawn as often, so one ticker runs from
the start to :meth:`close`.
"""
from __future__ import annotations

import sys
import threading
import time


class Progress:
    """``say`` lines on ``print_line``; ``bar``: draw a tqdm bar on stderr from the first
    result (False: the heartbeat goes on instead, e.g. ``--quiet``)."""

    EVERY_S = 10.0

    def __init__(self, print_line, prog: str, bar: bool = True):
        self.print_line, self.prog, self.draw = print_line, prog, bar
        self.stage = "setting up"
        self.t0 = self.last = self.t_stage = time.perf_counter()
        self.lock = threading.Lock()
        self.stopped = threading.Event()
        self.bar = None
        self.done = self.failed = self.episodes = 0
        threading.Thread(target=self._tick, daemon=True).start()

    def say(self, line) -> None:
        with self.lock:
            if self.bar is not None:
                self.bar.write(str(line), file=sys.stderr)
            else:
                self.print_line(line)
            self.last = time.perf_counter()

    def _tick(self) -> None:
        while not self.stopped.wait(0.5):
            now = time.perf_counter()
            if now - self.last < self.EVERY_S:
                continue
            with self.lock:
                if self.stopped.is_set():
                    return
                if self.bar is not None:
                    self.bar.refresh()
                else:
                    stage = self.stage() if callable(self.stage) else self.stage
                    self.print_line(f"{self.prog}: {now - self.t0:.0f} s: {stage}")
                self.last = now

    def __call__(self, n, total, item, result) -> None:
        """After each stored result (the coordinator's ``progress``): ``result`` a run's dict
        (``status``, and the episodes of a done run) or any other value (counted as done)."""
        with self.lock:
            if n == 1 or self.bar is None and self.draw:
                self._new_bar(total)
            status = result.get("status", "done") if isinstance(result, dict) else "done"
            if status == "done":
                self.done += 1
                if isinstance(result, dict):
                    self.episodes += (result.get("episodes_train", 0)
                                      + result.get("episodes_heldout", 0))
            else:
                self.failed += 1
            if self.bar is not None:
                self.bar.update(n - self.bar.n)
                self.bar.set_postfix(done=self.done, failed=self.failed, left=total - n,
                                     eps_per_s=f"{self.episodes / self._since():.0f}")
                self.last = time.perf_counter()

    def _new_bar(self, total: int) -> None:
        """A stage's first result: its own counts, and its bar (when drawing)."""
        self.done = self.failed = self.episodes = 0
        if self.bar is not None:
            self.bar.close()
            self.bar = None
        if self.draw:
            from tqdm import tqdm

            self.bar = tqdm(total=total, unit="result", file=sys.stderr, desc=self.prog)

    def running(self, stage: str) -> None:
        """The work begins (``stage``: what the heartbeat says): the bar's episodes per
        second are counted from now."""
        self.stage, self.t_stage = stage, time.perf_counter()

    def _since(self) -> float:
        return max(1e-9, time.perf_counter() - self.t_stage)

    def close(self) -> None:
        self.stopped.set()
        with self.lock:
            if self.bar is not None:
                self.bar.close()
                self.bar = None
