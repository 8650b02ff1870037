"""The ``--log`` writer, apart from the control loop: a thread behind a bounded queue.

The loop hands each frame to :meth:`LogWriter.put`, which never blocks: when the queue is full
the frame is dropped and counted (``dropped``). The thread takes frames from the queue and
writes them with a python-can ``Logger`` (``.log``, ``.asc``, ``.blf``); a slow write (a BLF
block being compressed, a slow disk) delays the log, not a control cycle. :meth:`close` writes
what is queued and closes the file.

The queue holds ``capacity`` frames: at the matrix's full rate (about 3,000 frames/s both ways)
the default holds some 20 s of traffic, far more than a write ever takes, so a log stays lossless
unless the disk stalls for that long.
"""

from __future__ import annotations

import queue
import threading
from collections.abc import Callable

import can

#: default queue capacity, frames
LOG_QUEUE_FRAMES = 65536

_STOP = object()


class LogWriter:
    def __init__(
        self,
        sink: Callable[[can.Message], None],
        *,
        capacity: int = LOG_QUEUE_FRAMES,
        close: Callable[[], None] | None = None,
        name: str = "mr-ecu-log",
    ) -> None:
        if capacity < 1:
            raise ValueError(f"capacity: must be >= 1, got {capacity}")
        self._sink = sink
        self._close = close
        self._q: queue.Queue = queue.Queue(maxsize=capacity)
        self.queued = 0  # frames accepted by put
        self.written = 0  # frames the sink took
        self.dropped = 0  # frames refused because the queue was full
        self.write_errors = 0
        self.first_error: BaseException | None = None
        self._closed = False
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)
        self._thread.start()

    @classmethod
    def to_file(cls, path: str, **kw) -> LogWriter:
        """A writer to a python-can ``Logger`` for ``path`` (format by extension)."""
        logger = can.Logger(path)
        return cls(logger.on_message_received, close=logger.stop, **kw)

    def put(self, msg: can.Message) -> bool:
        """Queue ``msg`` (the writer keeps it: pass a copy of a frame that is used elsewhere).
        False when it was dropped. Never blocks."""
        if self._closed:
            self.dropped += 1
            return False
        try:
            self._q.put_nowait(msg)
        except queue.Full:
            self.dropped += 1
            return False
        self.queued += 1
        return True

    __call__ = put

    def _run(self) -> None:
        while True:
            msg = self._q.get()
            if msg is _STOP:
                return
            try:
                self._sink(msg)
                self.written += 1
            except Exception as exc:  # a full disk: count, keep draining, report at the end
                self.write_errors += 1
                if self.first_error is None:
                    self.first_error = exc

    def close(self, timeout_s: float | None = 30.0) -> None:
        """Write what is queued, stop the thread, close the file."""
        if self._closed:
            return
        self._closed = True
        self._q.put(_STOP)  # blocks only while the queue is full: the thread is draining it
        self._thread.join(timeout_s)
        if self._close is not None:
            self._close()
