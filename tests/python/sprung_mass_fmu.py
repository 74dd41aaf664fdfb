"""A one-car sprung-mass vehicle as a Python FMU (pythonfmu, PyPI), written
from docs/model.md "Vehicles" (sprung-mass) and docs/fmi.md, not from
railcosim's code: a third-party tool's FMU for tests/fmi.rs.

    pythonfmu build -f sprung_mass_fmu.py --no-variable-step --handle-state

Per axle: a sprung mass m_s = M_c/4 + M_b/2 on a spring k (the primary in
series with half the secondary) and a damper c (half the secondary) over the
wheelset mass M_w; DOFs from static equilibrium, down positive; the contact
force F pushes the wheelset up, so its load is -(F - F_static). Newmark
(beta, gamma) with the step size of doStep. The car's accelerations: the
mean of its four sprung masses (centre), of the front two, of the rear two.

Set FAIL_AT_STEP (HANG_AT_STEP) in the environment to make doStep abort the
process (sleep for an hour) there: a crashing (hanging) FMU for the tests.
"""
import copy
import os
import time

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real

W = 4  # wheelsets: one car
G = 9.81  # m/s^2 (docs/model.md)

# Scenario fields railcosim sets (docs/fmi.md), with the defaults of
# scenarios/default.toml.
PARAMETERS = {
    "run.speed_kmh": 300.0,
    "run.approach_m": 50.0,
    "train.car_spacing_m": 25.0,
    "train.car.body_mass_kg": 41750.0,
    "train.car.bogie_mass_kg": 3040.0,
    "train.car.wheelset_mass_kg": 1780.0,
    "train.car.primary_stiffness_n_per_m": 1.18e6,
    "train.car.secondary_stiffness_n_per_m": 5.30e5,
    "train.car.secondary_damping_ns_per_m": 9.02e4,
    "train.car.half_bogie_distance_m": 8.75,
    "train.car.half_wheelbase_m": 1.25,
    "integration.newmark_beta": 0.25,
    "integration.newmark_gamma": 0.5,
    # 1: answer up positive (w, v and the accelerations negated), as a model
    # from another tool might; a mapping file's scales turn it back.
    "convention.up_positive": 0.0,
}


class SprungMassCar(Fmi2Slave):
    author = "railcosim tests"
    description = "One car of four sprung masses (docs/model.md)"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.p = dict(PARAMETERS)
        self.force = [0.0] * W
        self.static = [0.0] * W
        # Per axle: [u, v, a] of (sprung mass, wheelset).
        self.axles = [[[0.0, 0.0], [0.0, 0.0], [0.0, 0.0]] for _ in range(W)]
        self.step = 0
        self.ready = False
        for name in PARAMETERS:
            self.register_variable(Real(
                name, causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed,
                getter=lambda n=name: self.p[n], setter=lambda v, n=name: self._set(n, v)))
        for j in range(W):
            self.register_variable(Real(
                f"contact_force_n[{j + 1}]", causality=Fmi2Causality.input,
                getter=lambda j=j: self.force[j], setter=lambda v, j=j: self._force(j, v)))
        for base, fn in [
            ("wheel_x_m", lambda j: self.x(j)),
            ("wheel_w_m", lambda j: self.sign() * self.axles[j][0][1]),
            ("wheel_v_ms", lambda j: self.sign() * self.axles[j][1][1]),
            ("static_contact_force_n", lambda j: self.static[j]),
        ]:
            for j in range(W):
                self.register_variable(Real(
                    f"{base}[{j + 1}]", causality=Fmi2Causality.output,
                    getter=lambda j=j, fn=fn: fn(j)))
        for base, fn in [
            ("car_centre_acc_ms2", lambda: self.sign() * (sum(a[2][0] for a in self.axles) / 4.0)),
            ("car_front_acc_ms2", lambda: self.sign() * ((self.axles[0][2][0] + self.axles[1][2][0]) / 2.0)),
            ("car_rear_acc_ms2", lambda: self.sign() * ((self.axles[2][2][0] + self.axles[3][2][0]) / 2.0)),
        ]:
            self.register_variable(Real(
                f"{base}[1]", causality=Fmi2Causality.output, getter=fn))

    def sign(self):
        return -1.0 if self.p["convention.up_positive"] else 1.0

    def _set(self, name, value):
        self.p[name] = value

    def _force(self, j, value):
        self.force[j] = value

    def exit_initialization_mode(self):
        p = self.p
        ms = p["train.car.body_mass_kg"] / 4.0 + p["train.car.bogie_mass_kg"] / 2.0
        mw = p["train.car.wheelset_mass_kg"]
        ks = 0.5 * p["train.car.secondary_stiffness_n_per_m"]
        kp = p["train.car.primary_stiffness_n_per_m"]
        self.m = (ms, mw)
        self.k = ks * kp / (ks + kp)
        self.c = 0.5 * p["train.car.secondary_damping_ns_per_m"]
        load = (ms + mw) * G
        self.static = [load] * W
        self.force = [load] * W
        lc, lt = p["train.car.half_bogie_distance_m"], p["train.car.half_wheelbase_m"]
        o = [lc + lt, lc - lt, -lc + lt, -lc - lt]
        self.offsets = [o[0] - x for x in o]
        self.ready = True
        return True

    def x(self, j):
        p = self.p
        return -p["run.approach_m"] + p["run.speed_kmh"] / 3.6 * (self.step * self.h) - self.offsets[j] \
            if self.ready and hasattr(self, "h") else -p["run.approach_m"] - self.offsets[j]

    def do_step(self, current_time, step_size):
        if os.environ.get("FAIL_AT_STEP") == str(self.step + 1):
            os.abort()
        if os.environ.get("HANG_AT_STEP") == str(self.step + 1):
            time.sleep(3600)
        self.h = step_size
        beta, gamma = self.p["integration.newmark_beta"], self.p["integration.newmark_gamma"]
        h = step_size
        m, k, c = self.m, self.k, self.c
        # Newmark: (K + gamma/(beta h) C + M/(beta h^2)) u1 = p1 + M(...) + C(...)
        a0, a1 = 1.0 / (beta * h * h), gamma / (beta * h)
        a2, a3 = 1.0 / (beta * h), 1.0 / (2.0 * beta) - 1.0
        a4, a5 = gamma / beta - 1.0, h * (gamma / (2.0 * beta) - 1.0)
        kk = [[k, -k], [-k, k]]
        cc = [[c, -c], [-c, c]]
        keff = [[kk[r][s] + a1 * cc[r][s] + (a0 * m[r] if r == s else 0.0) for s in range(2)] for r in range(2)]
        det = keff[0][0] * keff[1][1] - keff[0][1] * keff[1][0]
        for j in range(W):
            u, v, a = self.axles[j]
            load = [0.0, -(self.force[j] - self.static[j])]
            rhs = [load[r] + m[r] * (a0 * u[r] + a2 * v[r] + a3 * a[r])
                   + sum(cc[r][s] * (a1 * u[s] + a4 * v[s] + a5 * a[s]) for s in range(2))
                   for r in range(2)]
            u1 = [(keff[1][1] * rhs[0] - keff[0][1] * rhs[1]) / det,
                  (keff[0][0] * rhs[1] - keff[1][0] * rhs[0]) / det]
            acc = [a0 * (u1[r] - u[r]) - a2 * v[r] - a3 * a[r] for r in range(2)]
            vel = [v[r] + h * ((1.0 - gamma) * a[r] + gamma * acc[r]) for r in range(2)]
            self.axles[j] = [u1, vel, acc]
        self.step += 1
        return True

    # The state is more than the variables: the axles and the step.
    def _get_fmu_state(self):
        return {"axles": copy.deepcopy(self.axles), "step": self.step,
                "force": list(self.force), "h": getattr(self, "h", None)}

    def _set_fmu_state(self, state):
        self.axles = copy.deepcopy(state["axles"])
        self.step = state["step"]
        self.force = list(state["force"])
        if state["h"] is not None:
            self.h = state["h"]
