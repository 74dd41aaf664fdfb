"""Drive one of our exported FMUs with fmpy (PyPI), a master that is not us.

python3 fmpy_drive.py FILE.fmu STEPS

Validates the FMU (fmpy.validation), then steps it at its DefaultExperiment
step size under prescribed contact forces: the static load plus
1000 N * sin(2 pi 5 Hz t) on every wheelset. Prints JSON: the validation
problems, the static loads, and per step the forces set and the outputs
read (wheel_w_m, wheel_v_ms per wheelset; car_centre/front/rear_acc_ms2 per
car). Floats are printed with repr: they read back to the same bits.
"""
import json
import math
import sys

from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
from fmpy.validation import validate_fmu

fmu, steps = sys.argv[1], int(sys.argv[2])
problems = validate_fmu(fmu)
md = read_model_description(fmu)
vr = {v.name: v.valueReference for v in md.modelVariables}
wheels = sum(1 for n in vr if n.startswith("contact_force_n["))
cars = sum(1 for n in vr if n.startswith("car_centre_acc_ms2["))
def refs(base, n):
    return [vr[f"{base}[{j}]"] for j in range(1, n + 1)]
h = float(md.defaultExperiment.stepSize)
slave = FMU2Slave(guid=md.guid, unzipDirectory=extract(fmu),
                  modelIdentifier=md.coSimulation.modelIdentifier, instanceName="fmpy")
slave.instantiate()
slave.setupExperiment(startTime=0.0)
slave.enterInitializationMode()
slave.exitInitializationMode()
static = slave.getReal(refs("static_contact_force_n", wheels))
out = {"problems": [str(p) for p in problems], "static": static, "steps": []}
half = steps // 2
saved = None
def forces_at(n):
    t = (n + 1) * h
    return [f + 1000.0 * math.sin(2 * math.pi * 5.0 * t) for f in static]
for n in range(steps):
    if n == half and md.coSimulation.canSerializeFMUstate:
        # The state at the half, serialized to bytes and the handle freed.
        state = slave.getFMUstate()
        saved = slave.serializeFMUstate(state)
        slave.freeFMUstate(state)
    forces = forces_at(n)
    slave.setReal(refs("contact_force_n", wheels), forces)
    slave.doStep(currentCommunicationPoint=n * h, communicationStepSize=h)
    out["steps"].append({
        "forces": forces,
        "w": slave.getReal(refs("wheel_w_m", wheels)),
        "v": slave.getReal(refs("wheel_v_ms", wheels)),
        "centre": slave.getReal(refs("car_centre_acc_ms2", cars)),
        "front": slave.getReal(refs("car_front_acc_ms2", cars)),
        "rear": slave.getReal(refs("car_rear_acc_ms2", cars)),
    })
# From the serialized half-way state, the second half again: the same
# outputs at the end, bit for bit (repr of the floats compared).
if saved is not None:
    last = slave.getReal(refs("wheel_w_m", wheels) + refs("car_centre_acc_ms2", cars))
    slave.setFMUstate(slave.deSerializeFMUstate(saved))
    for n in range(half, steps):
        slave.setReal(refs("contact_force_n", wheels), forces_at(n))
        slave.doStep(currentCommunicationPoint=n * h, communicationStepSize=h)
    again = slave.getReal(refs("wheel_w_m", wheels) + refs("car_centre_acc_ms2", cars))
    out["serialized_state_replays"] = [repr(x) for x in last] == [repr(x) for x in again]
    out["serialized_bytes"] = len(saved)
slave.terminate()
slave.freeInstance()
print(json.dumps(out))
