#!/usr/bin/env python3
"""A railcosim vehicle in Python: one sprung mass per axle (the physics of the
built-in `sprung-mass` model), written from docs/protocol.md only.

It joins a run like any vehicle node: reads the resolved scenario from the
master's queryable, declares its liveliness token after its subscriptions,
says hello (with its affine response: the master then needs one exchange per
coupling window) until welcomed, answers every Advance with the window's
Wheels and every Commit with the window's car-body accelerations, until the
End.

    python3 railcosim_vehicle.py --run-id RUN --connect tcp/127.0.0.1:7447 [--cars 1-10]
    python3 railcosim_vehicle.py --run-id {run_id} --zenoh-config {zenoh_config}   (railcosim run --vehicle-cmd)

Needs only `pip install eclipse-zenoh` (and Python >= 3.9).
"""

import argparse
import json
import queue
import struct
import sys
import time

import zenoh

PROTOCOL = 3

# Force increment of the impulse responses (N): the Markov parameters.
IMPULSE_N = 1000.0


# --- Encoding (docs/protocol.md "Encoding": packed little-endian) ----------

class Reader:
    def __init__(self, b: bytes):
        self.b, self.i = b, 0

    def take(self, fmt):
        v = struct.unpack_from("<" + fmt, self.b, self.i)
        self.i += struct.calcsize("<" + fmt)
        return v[0] if len(v) == 1 else v

    def u32(self):
        return self.take("I")

    def u64(self):
        return self.take("Q")

    def f64(self):
        return self.take("d")

    def boolean(self):
        return self.take("B") != 0

    def string(self):
        n = self.u64()
        s = self.b[self.i:self.i + n].decode("utf-8")
        self.i += n
        return s

    def f64s(self):
        return [self.f64() for _ in range(self.u64())]

    def header(self):
        return self.u32(), self.u64(), self.u32()

    def done(self):
        if self.i != len(self.b):
            raise ValueError(f"{len(self.b) - self.i} trailing bytes")


def string(s: str) -> bytes:
    b = s.encode("utf-8")
    return struct.pack("<Q", len(b)) + b


def header(step: int, iteration: int, protocol=PROTOCOL) -> bytes:
    return struct.pack("<IQI", protocol, step, iteration)


def wheel(x, w, v, assumed) -> bytes:
    # x_m, w_m, v_ms, prescribed_force_n: Option<f64> = None, assumed_force_n
    return struct.pack("<dddBd", x, w, v, 0, assumed)


def f64s(xs) -> bytes:
    return struct.pack("<Q", len(xs)) + struct.pack(f"<{len(xs)}d", *xs)


def response(markov, wheelsets) -> bytes:
    # Option<Response> = Some: exact (linear model), lags, one block per axle
    # (axles do not respond to each other), each block's H_0 … H_{lags-1}.
    out = struct.pack("<BBI", 1, 1, len(markov)) + struct.pack("<Q", wheelsets)
    for j in range(wheelsets):
        out += struct.pack("<II", j, 1) + f64s(markov)
    return out


def hello(protocol, digest, model, first_car, cars, static, wheels, markov) -> bytes:
    return (struct.pack("<I", protocol) + string(digest) + string(model)
            + struct.pack("<III", first_car, cars, 4 * cars)
            + f64s(static)
            + struct.pack("<Q", len(wheels)) + b"".join(wheels)
            + response(markov, 4 * cars))


def wheels_msg(step, iteration, steps, wheels) -> bytes:
    return (header(step, iteration) + struct.pack("<I", steps)
            + struct.pack("<Q", len(wheels)) + b"".join(wheels))


def committed_msg(step, steps, cars) -> bytes:
    return (header(step, 0) + struct.pack("<I", steps)
            + struct.pack("<Q", len(cars)) + b"".join(struct.pack("<ddd", *c) for c in cars))


# --- Physics: per axle M = diag(ms, mw), spring k and damper c between them --

class SprungMasses:
    """Per axle: sprung mass M_c/4 + M_b/2 over the wheelset on the primary
    stiffness in series with half the secondary, damped by half the secondary
    damper (docs/model.md, `sprung-mass`). Newmark, average acceleration."""

    def __init__(self, scenario, derived, first_car, cars):
        car = scenario["train"]["car"]
        self.ms = car["body_mass_kg"] / 4.0 + car["bogie_mass_kg"] / 2.0
        self.mw = car["wheelset_mass_kg"]
        ks = 0.5 * car["secondary_stiffness_n_per_m"]
        kp = car["primary_stiffness_n_per_m"]
        self.k = ks * kp / (ks + kp)
        self.c = 0.5 * car["secondary_damping_ns_per_m"]
        integ = scenario["integration"]
        b, g, dt = integ["newmark_beta"], integ["newmark_gamma"], derived["dt_s"]
        self.a0, self.a1, self.a2 = 1 / (b * dt * dt), g / (b * dt), 1 / (b * dt)
        self.a3, self.a4, self.a5 = 1 / (2 * b) - 1, g / b - 1, dt / 2 * (g / b - 2)
        self.a6, self.a7 = dt * (1 - g), g * dt
        self.dt = dt
        # Effective matrix K + a0 M + a1 C, inverted once (2x2).
        kc = self.k + self.a1 * self.c
        e11, e12, e22 = kc + self.a0 * self.ms, -kc, kc + self.a0 * self.mw
        det = e11 * e22 - e12 * e12
        self.inv = (e22 / det, -e12 / det, e11 / det)
        self.static_n = derived["static_axle_load_n"]
        first = 4 * (first_car - 1)
        self.offsets = derived["axle_offsets_m"][first:first + 4 * cars]
        self.x0, self.speed = derived["front_axle_start_m"], derived["speed_ms"]
        self.cars = cars

    def initial(self):
        n = len(self.offsets)
        return {"step": 0, "forces": [self.static_n] * n,
                "axles": [(0.0, 0.0, 0.0, 0.0, 0.0, 0.0)] * n}  # us, uw, vs, vw, as, aw

    def advance(self, state, forces):
        out = []
        for (us, uw, vs, vw, as_, aw), f in zip(state["axles"], forces):
            fw = -(f - self.static_n)  # the contact pushes the wheel up (down positive)
            # rhs = f + M (a0 u + a2 v + a3 a) + C (a1 u + a4 v + a5 a)
            ps = self.a0 * us + self.a2 * vs + self.a3 * as_
            pw = self.a0 * uw + self.a2 * vw + self.a3 * aw
            qs = self.a1 * us + self.a4 * vs + self.a5 * as_
            qw = self.a1 * uw + self.a4 * vw + self.a5 * aw
            rs = self.ms * ps + self.c * (qs - qw)
            rw = fw + self.mw * pw + self.c * (qw - qs)
            i11, i12, i22 = self.inv
            ns, nw = i11 * rs + i12 * rw, i12 * rs + i22 * rw
            a_s = (ns - us) * self.a0 - vs * self.a2 - as_ * self.a3
            a_w = (nw - uw) * self.a0 - vw * self.a2 - aw * self.a3
            out.append((ns, nw, vs + as_ * self.a6 + a_s * self.a7,
                        vw + aw * self.a6 + a_w * self.a7, a_s, a_w))
        return {"step": state["step"] + 1, "forces": list(forces), "axles": out}

    def window(self, state, forces):
        """The states of a window's steps from `state`, one per force vector."""
        out = []
        for f in forces:
            state = self.advance(state, f)
            out.append(state)
        return out

    def markov(self, lags):
        """The wheelset's displacement l steps after a unit change of its
        contact force (m/N, l = 0 … lags-1), from rest: the model is linear,
        so this is its exact affine response (docs/protocol.md)."""
        n = len(self.offsets)
        rest = [self.static_n] * n
        kick = [f + IMPULSE_N for f in rest]
        states = self.window(self.initial(), [kick] + [rest] * (lags - 1))
        du = kick[0] - rest[0]
        return [st["axles"][0][1] / du for st in states]

    def wheels(self, state):
        t = state["step"] * self.dt
        return [wheel(self.x0 + self.speed * t - off, ax[1], ax[3], f)
                for off, ax, f in zip(self.offsets, state["axles"], state["forces"])]

    def car_accelerations(self, state):
        a = [ax[4] for ax in state["axles"]]
        return [(sum(a[4 * i:4 * i + 4]) / 4.0, (a[4 * i] + a[4 * i + 1]) / 2.0,
                 (a[4 * i + 2] + a[4 * i + 3]) / 2.0) for i in range(self.cars)]


# --- The node ---------------------------------------------------------------

def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--run-id", required=True)
    p.add_argument("--connect", help="the master's endpoint, tcp/HOST:PORT")
    p.add_argument("--zenoh-config",
                   help="a Zenoh configuration file: railcosim run's {zenoh_config} "
                        "(the endpoint and the run's credentials), or yours (TLS, a router)")
    p.add_argument("--cars", default="all", help="A-B (1-based) or all")
    p.add_argument("--vehicle-id", help="key chunk (default cars-A-B)")
    p.add_argument("--timeout-s", type=float, default=30.0)
    # Faults, for railcosim's tests of how the master treats a wrong model.
    p.add_argument("--fault", choices=["wrong-wheel-count", "nan", "silent", "protocol"])
    p.add_argument("--fault-step", type=int, default=10)
    a = p.parse_args()

    if a.zenoh_config is None and a.connect is None:
        p.error("give --connect or --zenoh-config")
    if a.zenoh_config is not None:
        conf = zenoh.Config.from_file(a.zenoh_config)
    else:
        conf = zenoh.Config()
        conf.insert_json5("mode", '"peer"')
        # Zenoh's peers listen on every interface unless told otherwise.
        conf.insert_json5("listen/endpoints", "[]")
        conf.insert_json5("scouting/gossip/enabled", "false")
    if a.connect is not None:
        conf.insert_json5("connect/endpoints", json.dumps([a.connect]))
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("transport/shared_memory/enabled", "false")
    session = zenoh.open(conf)
    root = f"railcosim/{a.run_id}"

    # The resolved scenario from the master (retry: it may not be up yet).
    reply, t0 = None, time.monotonic()
    while reply is None:
        for r in session.get(f"{root}/master/scenario", timeout=0.5):
            if r.ok is not None:
                reply = json.loads(r.ok.payload.to_bytes())
                break
        if reply is None:
            if time.monotonic() - t0 > a.timeout_s:
                sys.exit("python-vehicle: no answer to the scenario query")
            time.sleep(0.1)
    derived = reply["derived"]
    n_cars = derived["cars"]
    if a.cars == "all":
        first, last = 1, n_cars
    else:
        first, _, last = a.cars.partition("-")
        first, last = int(first), int(last or first)
    vid = a.vehicle_id or f"cars-{first}-{last}"
    model = SprungMasses(reply["scenario"], derived, first, last - first + 1)

    inbox = queue.Queue()
    session.declare_subscriber(f"{root}/master_to_vehicle/{vid}/*", lambda s: inbox.put(s))
    session.declare_subscriber(f"{root}/control/end", lambda s: inbox.put(s))
    session.liveliness().declare_subscriber(f"{root}/alive/track-bridge", lambda s: inbox.put(s))
    block = zenoh.CongestionControl.BLOCK
    hello_pub = session.declare_publisher(f"{root}/vehicle_to_master/{vid}/hello", congestion_control=block)
    wheels_pub = session.declare_publisher(f"{root}/vehicle_to_master/{vid}/wheels",
                                           congestion_control=block, express=True)
    committed_pub = session.declare_publisher(f"{root}/vehicle_to_master/{vid}/committed",
                                              congestion_control=block, express=True)
    # Token last: whoever sees it already knows our subscriptions.
    token = session.liveliness().declare_token(f"{root}/alive/vehicle-{vid}")

    committed = model.initial()
    name = "python sprung-mass"
    # Two windows of lags: with an exact response the master solves a window
    # with a prediction made a window earlier (docs/protocol.md, "Lookahead").
    lags = 2 * reply["scenario"]["coupling"]["window_steps"]
    h = hello(99 if a.fault == "protocol" else PROTOCOL, reply["digest"], name, first,
              model.cars, [model.static_n] * len(model.offsets), model.wheels(committed),
              model.markov(lags))
    print(f"python-vehicle: saying hello as {vid}", file=sys.stderr, flush=True)
    t0 = time.monotonic()
    welcomed = False
    while not welcomed:
        if time.monotonic() - t0 > a.timeout_s:
            sys.exit("python-vehicle: no welcome from the track-bridge node")
        hello_pub.put(h)
        try:
            s = inbox.get(timeout=0.2)
        except queue.Empty:
            continue
        if str(s.key_expr).endswith("/welcome"):
            r = Reader(s.payload.to_bytes())
            r.u32()
            ok, reason = r.boolean(), r.string()
            if not ok:
                sys.exit(f"python-vehicle: refused by the track-bridge node: {reason}")
            welcomed = True

    pending = None
    while True:
        try:
            s = inbox.get(timeout=0.5)
        except queue.Empty:
            continue
        key = str(s.key_expr)
        if key.endswith("/alive/track-bridge"):
            if s.kind == zenoh.SampleKind.DELETE:
                sys.exit("python-vehicle: track-bridge node lost")
            continue
        b = s.payload.to_bytes()
        if key.endswith("/control/end"):
            r = Reader(b)
            r.u32()
            ok = r.boolean()
            r.u64()
            reason = r.string()
            if ok:
                return
            sys.exit(f"python-vehicle: the run stopped: {reason}")
        n = len(model.offsets)
        if key.endswith("/advance"):
            r = Reader(b)
            (_, step, iteration) = r.header()
            steps = r.u32()
            flat = r.f64s()
            r.done()
            if step != committed["step"] + 1 or steps < 1 or len(flat) != steps * n:
                print(f"python-vehicle: refused an advance of step {step}", file=sys.stderr)
                continue
            forces = [flat[k * n:(k + 1) * n] for k in range(steps)]
            pending = model.window(committed, forces)
            wheels = []
            for st in pending:
                w = model.wheels(st)
                if a.fault and st["step"] >= a.fault_step:
                    if a.fault == "wrong-wheel-count":
                        w = w[:-1]
                    if a.fault == "nan":
                        w0 = st["axles"][0]
                        w[0] = wheel(0.0, w0[1], w0[3], float("nan"))
                wheels += w
            if a.fault == "silent" and pending[-1]["step"] >= a.fault_step:
                continue  # alive, but no answer
            wheels_pub.put(wheels_msg(step, iteration, steps, wheels))
        elif key.endswith("/commit"):
            r = Reader(b)
            (_, step, _) = r.header()
            steps = r.u32()
            flat = r.f64s() if r.take("B") == 1 else None
            r.done()
            # Without forces: the whole last prediction; with forces: those
            # steps, advanced again from the committed state.
            fits = (pending is not None and steps == len(pending)) if flat is None \
                else steps >= 1 and len(flat) == steps * n
            if not fits or step != committed["step"] + 1:
                print(f"python-vehicle: refused a commit of step {step}", file=sys.stderr)
                continue
            if flat is not None:
                # The master converged these forces against our response: the
                # steps advanced under them are what it committed (its request
                # may have reached beyond them: the master looks a window ahead).
                pending = model.window(committed, [flat[k * n:(k + 1) * n] for k in range(steps)])
            cars = [c for st in pending for c in model.car_accelerations(st)]
            committed, pending = pending[-1], None
            committed_pub.put(committed_msg(step, steps, cars))
    del token


if __name__ == "__main__":
    main()
