#!/usr/bin/env python3
"""A third party on a run's bus (eclipse-zenoh from PyPI), for railcosim's
security tests: it connects with the Zenoh configuration it is given and, if
it gets in, publishes what only other roles may publish: a well-formed End
(the run is over), wheels for a vehicle, a batch of steps, garbage on the
hello key.

    inject.py CONFIG.json5 RUN_ID [--seconds S]

Prints "refused: …" and exits 3 when the session cannot be opened (no or a
wrong certificate, no credentials); prints "connected" once it is in, then
"injected N" at the end.
"""
import struct
import sys
import time

import zenoh


def string(s: str) -> bytes:
    b = s.encode()
    return struct.pack("<Q", len(b)) + b


def main():
    config, run = sys.argv[1], sys.argv[2]
    seconds = float(sys.argv[4]) if len(sys.argv) > 4 else 30.0
    conf = zenoh.Config.from_file(config)
    try:
        s = zenoh.open(conf)
    except Exception as e:  # noqa: BLE001 (any refusal is the answer)
        print(f"refused: {e}", file=sys.stderr, flush=True)
        sys.exit(3)
    print("connected", file=sys.stderr, flush=True)
    root = f"railcosim/{run}"
    # End { protocol 3, ok true, steps 0, reason "", summary_json "{}" }
    end = struct.pack("<IBQ", 3, 1, 0) + string("") + string("{}")
    # Wheels { header(3, step, 1), steps 1, 4 wheels far off the rail }
    t0, n = time.monotonic(), 0
    while time.monotonic() - t0 < seconds:
        n += 1
        wheels = (struct.pack("<IQI", 3, n, 1) + struct.pack("<I", 1) + struct.pack("<Q", 4)
                  + b"".join(struct.pack("<dddBd", 1.0, 0.5, 0.0, 0, 1e6) for _ in range(4)))
        s.put(f"{root}/control/end", end)
        s.put(f"{root}/vehicle_to_master/cars-1-1/wheels", wheels)
        s.put(f"{root}/to_monitor/steps", b"\x03\x00\x00\x00garbage")
        s.put(f"{root}/vehicle_to_master/evil/hello", bytes(range(50)))
        time.sleep(0.02)
    print(f"injected {n}", file=sys.stderr, flush=True)
    s.close()


if __name__ == "__main__":
    main()
