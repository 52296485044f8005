"""Progress of a run in simulated time: a tqdm bar on a terminal, sparse log lines otherwise.

Logs (batch jobs, Snakemake) get a line at most every `log_interval_s` of wall time and one at
the end, so a long run leaves a readable trace without flooding the log.
"""
from __future__ import annotations

import sys
import time as _time
from typing import TextIO


class Progress:
    """Context manager; call update(time, step, dt) as the run advances."""

    def __init__(self, end_time: float, enabled: bool | None = None, log_interval_s: float = 10.0,
                 stream: TextIO | None = None):
        if not end_time > 0:
            raise ValueError(f"progress end_time: got {end_time!r}; expected a positive time in s")
        self.end_time = float(end_time)
        self.stream = stream if stream is not None else sys.stderr
        self.enabled = enabled is not False
        is_terminal = bool(getattr(self.stream, "isatty", lambda: False)())
        self.use_bar = self.enabled and is_terminal
        self.log_interval_s = float(log_interval_s)
        self._bar = None
        self._start = 0.0
        self._last_log = 0.0
        self._last: tuple[float, int, float] | None = None
        self._logged_last = False

    def __enter__(self) -> "Progress":
        self._start = _time.monotonic()
        self._last_log = self._start
        if self.use_bar:
            from tqdm import tqdm
            self._bar = tqdm(total=round(self.end_time * 1e6, 3), unit="us", file=self.stream,
                             dynamic_ncols=True, bar_format="{l_bar}{bar}| {n:.1f}/{total:.1f} us "
                                                           "[{elapsed}<{remaining}{postfix}]")
        return self

    def update(self, time: float, step: int, dt: float) -> None:
        self._last = (float(time), int(step), float(dt))
        self._logged_last = False
        if not self.enabled:
            return
        if self._bar is not None:
            self._bar.n = min(round(time * 1e6, 3), self._bar.total)
            self._bar.set_postfix_str(f"step {step}, dt {dt:.2e} s", refresh=False)
            self._bar.refresh()
            return
        now = _time.monotonic()
        if now - self._last_log >= self.log_interval_s:
            self._log(now)

    def _log(self, now: float) -> None:
        if self._last is None:
            return
        t, step, dt = self._last
        percent = 100.0 * t / self.end_time
        print(f"t = {t:.3e} s of {self.end_time:.1e} s ({percent:.0f}%), step {step}, dt {dt:.1e} s, "
              f"{now - self._start:.1f} s wall", file=self.stream, flush=True)
        self._last_log = now
        self._logged_last = True

    def __exit__(self, *exc) -> None:
        if self._bar is not None:
            self._bar.close()
            self._bar = None
        elif self.enabled and not self._logged_last:
            self._log(_time.monotonic())
        return None


def make_progress(end_time: float, enabled: bool | None = None, log_interval_s: float = 10.0,
                  stream: TextIO | None = None) -> Progress:
    """A progress reporter: bar when the stream (stderr) is a terminal and enabled is not False,
    log lines every log_interval_s when it is not, nothing when enabled is False."""
    return Progress(end_time, enabled=enabled, log_interval_s=log_interval_s, stream=stream)
