"""A request to stop training: SIGTERM (a scheduler's pre-emption, `kill`) or SIGINT (Ctrl-C).

While a `StopRequest` is entered, the first such signal only marks the request: the trainer finishes the
iteration in progress, writes its checkpoint and returns, so nothing trained since the last periodic checkpoint
is lost, and `train.py resume=RUN` continues from there. The handlers are put back at the first signal, so a
second one acts at once (Ctrl-C twice interrupts immediately). Outside the main thread (where Python cannot set
handlers) it does nothing.
"""

from __future__ import annotations

import logging
import signal
import threading

log = logging.getLogger(__name__)

SIGNALS = (signal.SIGTERM, signal.SIGINT)


class StopRequest:
    """Context manager: `signum` is the first stop signal received while entered (None if none)."""

    def __init__(self) -> None:
        self.signum: int | None = None
        self._previous: dict[int, object] = {}

    @property
    def requested(self) -> bool:
        return self.signum is not None

    def _handle(self, signum, frame) -> None:
        self.signum = signum
        self._restore()
        log.warning("%s received: stopping after this iteration, with a checkpoint (send it again to stop at once)",
                    signal.Signals(signum).name)

    def _restore(self) -> None:
        for s, h in self._previous.items():
            signal.signal(s, h)
        self._previous = {}

    def __enter__(self) -> "StopRequest":
        if threading.current_thread() is threading.main_thread():
            self._previous = {s: signal.getsignal(s) for s in SIGNALS}
            for s in SIGNALS:
                signal.signal(s, self._handle)
        return self

    def __exit__(self, *exc) -> None:
        self._restore()
