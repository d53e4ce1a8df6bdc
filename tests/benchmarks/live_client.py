"""A Foxglove WebSocket client in its own process (as the Foxglove app is): subscribes to
the topics the shipped layout shows (``--all``: every topic advertised) and, when the
server goes away, prints what it received as one JSON object.  Used by
``bench_fly_loop.py --live``.

    python tests/benchmarks/live_client.py ws://127.0.0.1:8765 [--all]
"""

from __future__ import annotations

import asyncio
import json
import os
import sys

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

from livetools import Client  # noqa: E402


def layout_topics() -> set:
    """The topics docs/foxglove/layout.json subscribes to (as the Foxglove app would)."""
    import re

    text = open(os.path.join(os.path.dirname(__file__), "..", "..", "docs", "foxglove", "layout.json")).read()
    refs = re.findall(r'"(?:value|topicPath)": "([^"]+)"', text) + re.findall(r'"(/[a-z/_]+)": \{', text)
    return {r.split(".")[0] for r in refs}


async def run(url: str, everything: bool) -> dict:
    c = await Client.connect(url)
    wanted = None if everything else layout_topics()
    subscribed: set = set()
    while True:
        try:
            await c.pump(
                lambda c: {t for t in set(c.channels) - subscribed if wanted is None or t in wanted}, 1.0
            )
        except asyncio.TimeoutError:
            pass
        except Exception:  # the server stopped: the flight is over
            break
        new = {t for t in set(c.channels) - subscribed if wanted is None or t in wanted}
        if new:
            try:
                await c.subscribe(sorted(new))
            except Exception:  # the server stopped while new channels were being advertised
                break
            subscribed |= new
    return {t: len(v) for t, v in c.received.items()}


if __name__ == "__main__":
    print(json.dumps(asyncio.run(run(sys.argv[1], "--all" in sys.argv[2:]))))
