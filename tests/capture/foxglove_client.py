"""A small Foxglove WebSocket client (the SDK speaks foxglove.sdk.v1, the successor of foxglove.websocket.v1; same messages) on the `websockets` package.

It does what Foxglove's own app does with a live source: reads ``serverInfo`` and ``advertise``,
subscribes to the wanted topics, and collects each binary ``messageData`` frame (opcode 0x01,
uint32 subscription id, uint64 log time ns, payload) with the time it arrived.
"""

from __future__ import annotations

import asyncio
import json
import struct
import time


async def _collect(url: str, topics: list[str], seconds: float, read: bool = True, enough: int | None = None) -> dict:
    import websockets

    out: dict = {"server": None, "channels": {}, "messages": {t: [] for t in topics}}
    async with websockets.connect(url, subprotocols=["foxglove.sdk.v1", "foxglove.websocket.v1"], max_size=None) as ws:
        subs: dict[int, str] = {}
        loop = asyncio.get_running_loop()
        t_end = loop.time() + seconds
        while loop.time() < t_end:
            if enough is not None and all(len(v) >= enough for v in out["messages"].values()):
                break
            if not read and subs:  # a slow client: subscribed, then never reads again
                await asyncio.sleep(t_end - loop.time())
                break
            try:
                msg = await asyncio.wait_for(ws.recv(), timeout=max(0.01, t_end - loop.time()))
            except (asyncio.TimeoutError, websockets.ConnectionClosed):  # time is up / the server stopped
                break
            now = time.time_ns()
            if isinstance(msg, str):
                d = json.loads(msg)
                if d.get("op") == "serverInfo":
                    out["server"] = d
                elif d.get("op") == "advertise":
                    for c in d["channels"]:
                        out["channels"][c["topic"]] = c
                        if c["topic"] in topics and c["topic"] not in subs.values():
                            sid = len(subs) + 1
                            subs[sid] = c["topic"]
                            await ws.send(
                                json.dumps({"op": "subscribe", "subscriptions": [{"id": sid, "channelId": c["id"]}]})
                            )
            elif msg and msg[0] == 1:
                sid, log_time = struct.unpack_from("<IQ", msg, 1)
                if sid in subs:
                    out["messages"][subs[sid]].append((now, log_time, bytes(msg[13:])))
    return out


def collect(
    url: str,
    topics: list[str],
    seconds: float,
    connect_timeout: float = 30.0,
    read: bool = True,
    enough: int | None = None,
) -> dict:
    """Connect (retrying until the server is up), subscribe to ``topics``, collect for ``seconds``
    (or until each topic has ``enough`` messages)."""
    t_end = time.monotonic() + connect_timeout
    while True:
        try:
            return asyncio.run(_collect(url, topics, seconds, read, enough))
        except OSError:
            if time.monotonic() > t_end:
                raise
            time.sleep(0.2)


def jpeg_in(payload: bytes):
    """The JPEG image inside a foxglove.CompressedImage payload (protobuf), decoded; None if absent."""
    import cv2
    import numpy as np

    a, b = payload.find(b"\xff\xd8"), payload.rfind(b"\xff\xd9")
    if a < 0 or b < a:
        return None
    return cv2.imdecode(np.frombuffer(payload[a : b + 2], np.uint8), cv2.IMREAD_COLOR)
