#!/usr/bin/env python3
"""Independent cross-check of `sea identify` with numpy/scipy (test-only).

For two truth plants (the designed file's: Coulomb friction on both sides, 2048/1024 encoders;
and a friction-free one with 8192/4096 encoders) this script designs the identification
experiment with `sea identify design`, runs it with `sea run --file`, and fits the run twice:

1. `sea identify RUN.csv --experiment FILE --json`: the Rust time-domain fit (filtered equations
   of motion, instrumental variables).
2. Here, from scratch and by another method: numpy's FFT of every recorded period at the
   excited harmonics, averaged, and scipy's `least_squares` fitting the exact zero-order-hold
   model (scipy's `expm`) to the measured `q1/u`, `q2/u` in the frequency domain (output error,
   relative residuals, log parameters).

Checks: the nonparametric FRF here equals the one `sea identify` prints (same definition,
independent code); both fits recover m1, m2, k within 2 % of the truth; and they agree with each
other (m1, m2, k within 1 %; b1, b2 within 15 % on the friction-free plant, where the linear
frequency-domain model is the whole truth; with friction the FRF fit sees Coulomb friction as
extra damping, so its b1, b2 are not compared there).

Usage: python3 scripts/crosscheck_ident.py path/to/sea
"""
import csv
import json
import os
import tempfile

import numpy as np
from scipy import linalg
from scipy.optimize import least_squares

from seacheck import check, finish, sea



def read_run(path):
    with open(path) as f:
        r = csv.reader(f)
        head = next(r)
        # an empty cell is an absent value (docs/telemetry.md)
        data = np.array([[float(x) if x != "" else np.nan for x in row] for row in r])
    col = {n: i for i, n in enumerate(head)}
    return data[:, col["t"]], data[:, col["u"]], data[:, col["q1_meas"]], data[:, col["q2_meas"]]


def measured_frf(e, u, q1, q2, ts):
    ref = e["reference"]
    period = ref["period_s"]
    harm = sorted({int(c[0]) for c in ref["components"]})
    np_ = int(round(period / ts))
    start = int(np.ceil((ref["t0_s"] + ref["fade_in_s"] + period) / ts))
    periods = (len(u) - start) // np_
    seg = lambda x: x[start:start + periods * np_].reshape(periods, np_)
    # numpy's FFT: X[h] = sum_n x[n] exp(-2 pi j h n / N), the same coefficient sea-ident takes.
    U, Q1, Q2 = (np.fft.fft(seg(x), axis=1)[:, harm] for x in (u, q1, q2))
    h1 = Q1.mean(0) / U.mean(0)
    h2 = Q2.mean(0) / U.mean(0)
    return np.array(harm) / period, h1, h2, periods


def model_frf(theta, f, ts):
    m1, m2, k, b1, b2 = theta
    A = np.array([[0, 1, 0, 0], [-k / m1, -b1 / m1, k / m1, 0], [0, 0, 0, 1], [k / m2, 0, -k / m2, -b2 / m2]])
    B = np.array([0, 1 / m1, 0, 0])
    aug = np.zeros((5, 5))
    aug[:4, :4] = A
    aug[:4, 4] = B
    E = linalg.expm(aug * ts)
    phi, gam = E[:4, :4], E[:4, 4]
    out1, out2 = [], []
    for fr in f:
        z = np.exp(2j * np.pi * fr * ts)
        x = np.linalg.solve(z * np.eye(4) - phi, gam)
        out1.append(x[0])
        out2.append(x[2])
    return np.array(out1), np.array(out2)


def fit_frf(f, h1, h2, ts, guess):
    def resid(lt):
        g1, g2 = model_frf(np.exp(lt), f, ts)
        r = np.concatenate([(g1 - h1) / np.abs(h1), (g2 - h2) / np.abs(h2)])
        return np.concatenate([r.real, r.imag])

    sol = least_squares(resid, np.log(guess), x_scale=1.0, xtol=1e-12, ftol=1e-12, gtol=1e-12)
    return np.exp(sol.x), sol


NAMES = ["m1", "m2", "k", "b1", "b2"]
cases = {
    "friction, 2048/1024": lambda e: e,
    "no friction, 8192/4096": lambda e: {
        **e,
        "plant": {
            **e["plant"],
            "motor_friction": {},
            "link_friction": {},
            "motor_counts_per_rev": 8192,
            "link_counts_per_rev": 4096,
            "noise_rad": 1e-4,
        },
    },
}
with tempfile.TemporaryDirectory() as d:
    base = os.path.join(d, "ident.json")
    sea("identify", "design", "--out", base)
    designed = json.load(open(base))
    for label, edit in cases.items():
        e = edit(designed)
        path = os.path.join(d, "case.json")
        run = os.path.join(d, "run.csv")
        json.dump(e, open(path, "w"), indent=1)
        sea("run", "--file", path, "--out", run)
        rust = json.loads(sea("identify", run, "--experiment", path, "--json"))
        t, u, q1, q2 = read_run(run)
        ts = float(np.median(np.diff(t)))
        f, h1, h2, periods = measured_frf(e, u, q1, q2, ts)
        pts = rust["frf"]["points"]
        r1 = np.array([complex(*p["q1"]) for p in pts])
        r2 = np.array([complex(*p["q2"]) for p in pts])
        dev = max(np.max(np.abs(r1 - h1) / np.abs(h1)), np.max(np.abs(r2 - h2) / np.abs(h2)))
        check(f"{label}: FRF here = FRF of sea identify", dev < 1e-6 and len(pts) == len(f),
              f"{len(f)} harmonics, {periods} periods, largest relative difference {dev:.1e}")
        truth = e["plant"]["params"]
        guess = [e["nominal"][n] for n in NAMES]  # start from the prior, not the truth
        th, sol = fit_frf(f, h1, h2, ts, guess)
        py = dict(zip(NAMES, th))
        for n in ["m1", "m2", "k"]:
            tr, rv, pv = truth[n], rust[n]["value"], py[n]
            check(f"{label}: {n} within 2 % of the truth (Rust, Python)",
                  abs(rv / tr - 1) < 0.02 and abs(pv / tr - 1) < 0.02,
                  f"truth {tr:.5e}, sea identify {rv:.5e} ({100 * (rv / tr - 1):+.3f} %), "
                  f"scipy {pv:.5e} ({100 * (pv / tr - 1):+.3f} %)")
            check(f"{label}: {n} Rust and Python within 1 %", abs(rv / pv - 1) < 0.01,
                  f"ratio {rv / pv:.5f}")
        if "no friction" in label:
            for n in ["b1", "b2"]:
                rv, pv = rust[n]["value"], py[n]
                check(f"{label}: {n} Rust and Python within 15 %", abs(rv / pv - 1) < 0.15,
                      f"truth {truth[n]:.4e}, sea identify {rv:.4e}, scipy {pv:.4e}")
        print(f"     scipy least_squares: {sol.nfev} evaluations, cost {sol.cost:.3e}, status {sol.status}")

finish()
