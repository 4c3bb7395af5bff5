"""Reading what Foxglove reads, with readers we did not write: ``mcap`` (the file), its
protobuf and ROS 2 decoders (the messages) and ``websockets`` speaking Foxglove's WebSocket
protocol (``foxglove.sdk.v1``: JSON control messages, binary message data)."""

from __future__ import annotations

import asyncio
import csv
import json
import struct
import time
from collections import Counter, defaultdict
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import websockets
from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.records import Channel, Message
from mcap.stream_reader import StreamReader
from mcap_protobuf.decoder import DecoderFactory as ProtobufDecoders
from mcap_ros2._dynamic import generate_dynamic
from mcap_ros2.decoder import DecoderFactory as Ros2Decoders

SUBPROTOCOL = "foxglove.sdk.v1"


@dataclass
class Mcap:
    header_profile: str
    schemas: dict[str, tuple[str, str]]
    """topic -> (schema name, schema encoding)"""
    encodings: dict[str, str]
    counts: dict[str, int]
    """topic -> messages in the file (iterated)"""
    stat_counts: dict[str, int]
    """topic -> the count its statistics record says"""
    decoded: dict[str, list[tuple[int, Any]]] = field(default_factory=dict)
    """topic -> (log time ns, decoded message) for the topics asked for"""


def read_mcap(path: Path, decode: tuple[str, ...] = ()) -> Mcap:
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[ProtobufDecoders(), Ros2Decoders()])
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None
        chans = summary.channels
        topics = {cid: c.topic for cid, c in chans.items()}
        out = Mcap(
            reader.get_header().profile,
            {
                c.topic: (summary.schemas[c.schema_id].name, summary.schemas[c.schema_id].encoding)
                for c in chans.values()
            },
            {c.topic: c.message_encoding for c in chans.values()},
            {},
            {topics[cid]: n for cid, n in summary.statistics.channel_message_counts.items()},
        )
        counts: Counter[str] = Counter()
        for _, channel, _ in reader.iter_messages():
            counts[channel.topic] += 1
        out.counts = dict(counts)
        decoded: dict[str, list[tuple[int, Any]]] = defaultdict(list)
        if decode:
            for _, channel, message, obj in reader.iter_decoded_messages(topics=list(decode)):
                decoded[channel.topic].append((message.log_time, obj))
        out.decoded = dict(decoded)
    return out


def read_truncated(path: Path) -> tuple[Counter[str], int]:
    """A file its writer did not finish (killed): messages per topic in the chunks that were
    complete, and the last log time among them. MCAP's stream reader reads records in order
    and stops at the chunk being written when the writer died."""
    counts: Counter[str] = Counter()
    last = 0
    topics: dict[int, str] = {}
    with open(path, "rb") as f:
        try:
            for rec in StreamReader(f, skip_magic=False, emit_chunks=False).records:
                if isinstance(rec, Channel):
                    topics[rec.id] = rec.topic
                elif isinstance(rec, Message):
                    counts[topics[rec.channel_id]] += 1
                    last = max(last, rec.log_time)
        except McapError:
            pass  # the chunk being written
    return counts, last


def log_rows(path: Path) -> dict[str, list[dict[str, str]]]:
    """log.csv's rows per vehicle."""
    rows: dict[str, list[dict[str, str]]] = defaultdict(list)
    with open(path, newline="") as fh:
        for r in csv.DictReader(fh):
            rows[r["vehicle"]].append(r)
    return dict(rows)


async def live_messages(
    port: int, topics: tuple[str, ...], count: int, timeout: float = 90.0
) -> tuple[dict[str, Any], dict[str, list[tuple[int, bytes]]]]:
    """Connect to a Foxglove WebSocket server (retrying until it listens), subscribe to
    ``topics`` once they are advertised, and collect ``count`` messages of each: the
    advertised channels by topic and, per topic, (timestamp ns, payload)."""
    deadline = time.monotonic() + timeout
    while True:
        try:
            ws = await websockets.connect(f"ws://127.0.0.1:{port}", subprotocols=[SUBPROTOCOL])
            break
        except OSError:
            if time.monotonic() > deadline:
                raise
            await asyncio.sleep(0.2)
    channels: dict[str, Any] = {}
    got: dict[str, list[tuple[int, bytes]]] = {t: [] for t in topics}
    sub_topic: dict[int, str] = {}
    async with ws:
        assert ws.subprotocol == SUBPROTOCOL
        while any(len(v) < count for v in got.values()):
            left = deadline - time.monotonic()
            assert left > 0, (
                f"live messages after {timeout} s: { {t: len(v) for t, v in got.items()} }"
            )
            frame = await asyncio.wait_for(ws.recv(), left)
            if isinstance(frame, str):
                msg = json.loads(frame)
                if msg["op"] == "advertise":
                    subs = []
                    for ch in msg["channels"]:
                        channels[ch["topic"]] = ch
                        if ch["topic"] in topics:
                            sid = len(sub_topic) + 1
                            sub_topic[sid] = ch["topic"]
                            subs.append({"id": sid, "channelId": ch["id"]})
                    if subs:
                        await ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
                continue
            if frame[0] == 1:  # message data: opcode, subscription id, timestamp, payload
                sid, ts = struct.unpack_from("<IQ", frame, 1)
                got[sub_topic[sid]].append((ts, bytes(frame[13:])))
    return channels, got


def ros2_decoder(schema_name: str, schema_text: str) -> Any:
    """The ROS 2 (CDR) decoder of mcap-ros2-support for one message definition."""
    return generate_dynamic(schema_name, schema_text)[schema_name]
