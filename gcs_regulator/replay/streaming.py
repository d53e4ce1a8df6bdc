"""Re-stream a flight log: the vehicle's recorded packets sent to an endpoint at their timing."""

from __future__ import annotations

import gc
import queue
import sys
import threading
import time

from ..link.mavlink import connect
from .export import raw_vehicle_packets


def stream(
    path: str, url: str, speed: float = 1.0, say=print, clock=time.monotonic, sleep=time.sleep, on_send=None
) -> int:
    """Re-send the vehicle's recorded packets to ``url`` at the recorded timing / ``speed``.

    A reader thread decodes the log ahead into a bounded queue (decompressing a chunk takes
    milliseconds, which must not delay a send); the GIL switch interval is shortened while
    streaming so the sender gets the interpreter back within ~0.5 ms.

    ``clock`` and ``sleep`` are the schedule's time source (a test passes a simulated one);
    ``on_send(t, packet)``, when given, sees every packet at the clock time it went out.
    """
    conn = connect(url, 1, 1)
    q: queue.Queue = queue.Queue(maxsize=20000)
    done = object()

    def read():
        try:
            for item in raw_vehicle_packets(path):
                q.put(item)
        finally:
            q.put(done)

    old = sys.getswitchinterval()
    sys.setswitchinterval(0.0005)
    reader = threading.Thread(target=read, daemon=True, name="replay-reader")
    reader.start()
    # let the reader get ahead (a full queue, or the whole log) before the clock starts
    deadline = time.monotonic() + 2.0
    while reader.is_alive() and not q.full() and time.monotonic() < deadline:
        time.sleep(0.01)
    gc_was = gc.isenabled()
    gc.disable()  # a collection pass mid-stream would delay sends by milliseconds
    n = 0
    t0_log = None
    t0 = clock()
    try:
        while (item := q.get()) is not done:
            t_ns, buf = item
            if t0_log is None:
                t0_log = t_ns
            due = t0 + (t_ns - t0_log) / 1e9 / speed
            delay = due - clock()
            if delay > 0:
                # a plain sleep (no spinning): a process that sleeps is woken promptly by the
                # scheduler, while one that spins gets preempted for many milliseconds
                sleep(delay)
            conn.write(buf)
            if on_send is not None:
                on_send(clock(), buf)
            n += 1
    finally:
        sys.setswitchinterval(old)
        if gc_was:
            gc.enable()
        conn.close()
    say(f"replay: streamed {n} vehicle packets to {url} at {speed:g}x")
    return n
