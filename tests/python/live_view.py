#!/usr/bin/env python3
"""A third party watches a railcosim run live over the Foxglove WebSocket
protocol (foxglove.sdk.v1, as Foxglove's app speaks it), with the
`websockets` package from PyPI and no railcosim code: it takes the server's
channel advertisements, subscribes to every channel in one request, and
records each message until the run's final comfort message (plot/comfort
with running = false), then leaves.

    live_view.py URL OUT.json   -> OUT.json: {"channels": {topic: {...}},
                                              "messages": {topic: [[log_time_ns, payload], ...]}}

Prints "subscribed N" on stderr once its subscription is sent.
"""
import asyncio
import json
import struct
import sys

import websockets

# Binary opcodes of the server (Foxglove WebSocket protocol).
MESSAGE_DATA = 0x01


async def watch(url, out, expect_topics=6):
    async with websockets.connect(
        url, subprotocols=["foxglove.sdk.v1"], max_size=None, open_timeout=30
    ) as ws:
        channels = {}  # channel id -> advertisement
        subscribed = {}  # subscription id -> topic
        messages = {}
        while True:
            frame = await ws.recv()
            if isinstance(frame, str):
                msg = json.loads(frame)
                if msg.get("op") == "advertise":
                    for ch in msg["channels"]:
                        channels[ch["id"]] = ch
                    if len(channels) >= expect_topics and not subscribed:
                        subs = []
                        for i, (cid, ch) in enumerate(sorted(channels.items())):
                            subs.append({"id": i + 1, "channelId": cid})
                            subscribed[i + 1] = ch["topic"]
                        await ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
                        print(f"subscribed {len(subs)}", file=sys.stderr, flush=True)
                continue
            if frame[0] != MESSAGE_DATA:
                continue
            sub_id, log_time = struct.unpack_from("<IQ", frame, 1)
            payload = frame[13:].decode("utf-8")
            topic = subscribed[sub_id]
            messages.setdefault(topic, []).append([log_time, payload])
            if topic == "plot/comfort" and json.loads(payload).get("running") is False:
                break
    ads = {
        ch["topic"]: {
            "encoding": ch["encoding"],
            "schemaName": ch["schemaName"],
            "schema": ch["schema"],
            "schemaEncoding": ch.get("schemaEncoding"),
        }
        for ch in channels.values()
    }
    with open(out, "w") as f:
        json.dump({"channels": ads, "messages": messages}, f)


def main():
    url, out = sys.argv[1], sys.argv[2]
    asyncio.run(asyncio.wait_for(watch(url, out), timeout=600))


if __name__ == "__main__":
    main()
