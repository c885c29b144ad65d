"""A Foxglove WebSocket protocol client (subprotocol ``foxglove.sdk.v1``), as the Foxglove app
speaks it: it reads ``serverInfo`` and ``advertise``, subscribes to every advertised channel and
decodes each binary message-data frame with the protobuf schema the channel advertises.

Used by the viewer's test and its benchmark (``websockets`` and ``protobuf`` are pinned for
them); it runs its own asyncio loop in a thread.
"""
from __future__ import annotations

import asyncio
import base64
import json
import struct
import threading
import time

import websockets
from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

SUBPROTOCOL = 'foxglove.sdk.v1'
MESSAGE_DATA = 0x01      # binary opcode: u32 subscription id, u64 log time [ns], payload


def message_class(channel: dict):
    """The protobuf message class of an advertised channel, built from its schema."""
    if channel.get('encoding') != 'protobuf' or channel.get('schemaEncoding') != 'protobuf':
        raise ValueError(f"channel {channel.get('topic')!r}: encoding "
                         f"{channel.get('encoding')!r}, not protobuf")
    files = descriptor_pb2.FileDescriptorSet.FromString(base64.b64decode(channel['schema']))
    pool = descriptor_pool.DescriptorPool()
    for f in files.file:
        pool.Add(f)
    return message_factory.GetMessageClass(pool.FindMessageTypeByName(channel['schemaName']))


class FoxgloveClient:
    """Subscribes to every channel of the server at `url`; keeps per topic the newest decoded
    message (``latest``, unless ``decode=False``), the message count and the wall times
    [s, time.monotonic] of the first and last message (``counts``, ``first``, ``last``)."""

    def __init__(self, url: str, decode: bool = True):
        self.url = url
        self.decode = decode
        self.latest: dict[str, object] = {}
        self.counts: dict[str, int] = {}
        self.first: dict[str, float] = {}
        self.last: dict[str, float] = {}
        self.advertised: dict[str, dict] = {}
        self.server_info: dict | None = None
        self.subprotocol: str | None = None
        self.error: BaseException | None = None
        self._stop = threading.Event()
        self._thread = threading.Thread(target=lambda: asyncio.run(self._run()), daemon=True)

    def start(self) -> FoxgloveClient:
        self._thread.start()
        return self

    def stop(self, timeout: float = 10.0) -> None:
        self._stop.set()
        self._thread.join(timeout=timeout)

    async def _run(self) -> None:
        try:
            async with websockets.connect(self.url, subprotocols=[SUBPROTOCOL],
                                          max_size=None) as ws:
                self.subprotocol = ws.subprotocol
                channels: dict[int, tuple[str, object]] = {}
                while not self._stop.is_set():
                    try:
                        frame = await asyncio.wait_for(ws.recv(), 0.2)
                    except TimeoutError:
                        continue
                    if isinstance(frame, str):
                        await self._on_text(ws, json.loads(frame), channels)
                    elif frame and frame[0] == MESSAGE_DATA:
                        self._on_data(frame, channels)
        except Exception as exc:     # kept for the caller to report
            self.error = exc

    async def _on_text(self, ws, msg: dict, channels: dict) -> None:
        if msg.get('op') == 'serverInfo':
            self.server_info = msg
        elif msg.get('op') == 'advertise':
            subs = []
            for ch in msg['channels']:
                self.advertised[ch['topic']] = ch
                channels[ch['id']] = (ch['topic'], message_class(ch) if self.decode else None)
                subs.append({'id': ch['id'], 'channelId': ch['id']})
            await ws.send(json.dumps({'op': 'subscribe', 'subscriptions': subs}))

    def _on_data(self, frame: bytes, channels: dict) -> None:
        sub_id, _log_time = struct.unpack_from('<IQ', frame, 1)
        topic, cls = channels[sub_id]
        now = time.monotonic()
        self.first.setdefault(topic, now)
        self.last[topic] = now
        self.counts[topic] = self.counts.get(topic, 0) + 1
        if cls is not None:
            self.latest[topic] = cls.FromString(frame[13:])
