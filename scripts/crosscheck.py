#!/usr/bin/env python3
"""Independent cross-check of sea-lab's numbers with python-control and scipy (test-only).

1. The state-feedback gains for the paper's four pole sets: python-control's `acker`, compared with
   `sea gains --json` and with the paper's printed values.
2. The sampled closed-loop poles: scipy's matrix exponential (ZOH) and numpy's eigenvalues.
3. A trajectory: the `nominal` scenario under DFC, recomputed here from scratch (exact ZOH plant,
   references from scipy's impulse responses of the 4th-order prefilter, the flatness equations
   written out again) and compared with `sea run nominal --controller dfc --out`.

Usage: python3 scripts/crosscheck.py path/to/sea
"""
import csv
import json
import tempfile

import control
import numpy as np
from scipy import linalg, signal

from seacheck import check, finish, sea

m1, m2, k, b1, b2 = 2.2e-6, 4.0e-6, 0.14, 1.12e-4, 1.0e-4
A = np.array([[0, 1, 0, 0], [-k / m1, -b1 / m1, k / m1, 0], [0, 0, 0, 1], [k / m2, 0, -k / m2, -b2 / m2]])
B = np.array([[0], [1 / m1], [0], [0]])
TS = 5e-4


PRINTED = {
    (-100, -100, -100, -100): [-0.1056, 0.0007, 0.1119, -0.0006],
    (-50, -50, -50, -50): [-0.1936, 0.0003, 0.1940, -0.0003],
    (-75, -75, -100, -100): [-0.1345, 0.0006, 0.1380, -0.0006],
    (-120, -120, -125, -125): [-0.0445, 0.0009, 0.0587, -0.0006],
}
phi = linalg.expm(np.block([[A, B], [np.zeros((1, 5))]]) * TS)
Phi, Gam = phi[:4, :4], phi[:4, 4:]
for poles, printed in PRINTED.items():
    kp = np.asarray(control.acker(A, B, poles)).ravel()
    j = json.loads(sea("gains", "--poles=" + ",".join(str(p) for p in poles), "--json"))
    ks = np.array(j["K"])
    rel = np.max(np.abs(ks - kp)) / np.max(np.abs(kp))
    check(f"K{poles} vs python-control acker", rel < 1e-6, f"max rel diff {rel:.2e}")
    check(f"K{poles} vs paper", np.allclose(np.round(ks, 4), printed), f"{np.round(ks, 4)}")
    ev = np.linalg.eigvals(Phi - Gam @ ks.reshape(1, 4))
    s = np.sort_complex(np.log(ev) / TS)
    mine = np.sort_complex(np.array([p["re"] + 1j * p["im"] for p in j["sampled_closed_loop"]]))
    check(f"sampled poles {poles}", np.max(np.abs(s - mine)) < 1e-6 * np.max(np.abs(s)), f"{np.round(s, 2)}")

# Trajectory: nominal scenario, DFC, exact velocities, truth = nominal.
e = json.loads(sea("show", "nominal"))
ref = e["reference"]
t0, amp, w = ref["t0_s"], ref["amplitude"], ref["prefilter_rad_s"]
n = round(e["duration_s"] / TS)
t = np.arange(n) * TS
i0 = round(t0 / TS)
tau = np.arange(n - i0) * TS  # time since the step, equally spaced from 0
H = signal.TransferFunction([w**4], np.poly([-w] * 4))
_, step = signal.step(H, T=tau)
derivs = [step]
for jd in range(1, 5):
    num = np.polymul([1] + [0] * (jd - 1), [w**4])  # s^(j-1) w^4 / (s+w)^4, impulse = j-th derivative of step
    _, imp = signal.impulse(signal.TransferFunction(num, np.poly([-w] * 4)), T=tau)
    derivs.append(imp)
y = []
for d in derivs:
    full = np.zeros(n)
    full[i0 + 1:] = amp * d[1:] / k  # at the step instant itself sea evaluates tau = 0 -> 0
    y.append(full)
K = np.asarray(control.acker(A, B, [-100] * 4)).ravel()
x = np.zeros(4)
q2 = np.empty(n)
for i in range(n):
    q2[i] = x[2]
    xr = np.array([m2 * y[2][i] + b2 * y[1][i] + k * y[0][i], m2 * y[3][i] + b2 * y[2][i] + k * y[1][i], k * y[0][i], k * y[1][i]])
    ur = m1 * m2 * y[4][i] + (m1 * b2 + m2 * b1) * y[3][i] + (b1 * b2 + k * (m1 + m2)) * y[2][i] + k * (b1 + b2) * y[1][i]
    u = np.clip(ur + K @ (xr - x), -0.2, 0.2)
    x = Phi @ x + Gam.ravel() * u
with tempfile.NamedTemporaryFile(suffix=".csv") as f:
    sea("run", "nominal", "--controller", "dfc", "--out", f.name)
    rows = list(csv.DictReader(open(f.name)))
q2_sea = np.array([float(r["q2_true"]) for r in rows])
diff = np.max(np.abs(q2_sea - q2))
check("nominal DFC trajectory q2 vs scipy re-implementation", len(rows) == n and diff < 1e-6, f"{n} samples, max |diff| {diff:.2e} rad")
# The committed JSON Schema accepts every scenario file and rejects a typo'd field.
import glob
import os

import jsonschema

root = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")
schema = json.load(open(os.path.join(root, "schema", "experiment.schema.json")))
files = sorted(glob.glob(os.path.join(root, "scenarios", "*.json")))
bad = []
for f in files:
    try:
        jsonschema.validate(json.load(open(f)), schema)
    except jsonschema.ValidationError as err:
        bad.append(f"{os.path.basename(f)}: {err.message}")
check("scenario files valid against schema/experiment.schema.json", not bad and len(files) == 8, "; ".join(bad) or f"{len(files)} files")
typo = json.load(open(files[0]))
typo["controller"]["polse"] = 1
try:
    jsonschema.validate(typo, schema)
    rejected = False
except jsonschema.ValidationError:
    rejected = True
check("schema rejects an unknown field", rejected, "controller.polse")
finish()
