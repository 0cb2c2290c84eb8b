#!/usr/bin/env python3
"""Independent cross-check of `sea bode` and `sea locus` with python-control, scipy and numpy
(test-only).

For a few settings, `sea bode --json --matrices` gives the sampled closed loop's matrices
(M, B, C, D, read off the Rust controller) and its Bode curves. Here:

1. The plant rows of B (disturbance torques held over a sample) are rebuilt with scipy's matrix
   exponential from the paper's A and E.
2. python-control evaluates the same state-space system on the unit circle
   (`StateSpace(M, B, C, D, Ts)` at z = e^{j w Ts}); every response's magnitude and (unwrapped)
   phase must agree with sea's to 1e-9 relative (phase relative to max(|phase|, 1 deg)).
3. The DOb locus: numpy's eigenvalues of M at a grid point agree with `sea locus` (spectral
   radius to 1e-9 relative; the set to 1e-5, as repeated eigenvalues are ill-conditioned), and at each
   unit-circle crossing `sea locus` reports, numpy finds the spectral radius below 1 just on the
   stable side and above 1 just on the other.

Usage: python3 scripts/crosscheck_design.py path/to/sea
"""

import control
import numpy as np
from scipy import linalg

from seacheck import check, finish
from seacheck import sea_json as sea

m1, m2, k, b1, b2 = 2.2e-6, 4.0e-6, 0.14, 1.12e-4, 1.0e-4
A = np.array([[0, 1, 0, 0], [-k / m1, -b1 / m1, k / m1, 0], [0, 0, 0, 1], [k / m2, 0, -k / m2, -b2 / m2]])
E = np.array([[0, 0], [-1 / m1, 0], [0, 0], [0, -1 / m2]])
RTOL = 1e-9

# (response, output row, input column) of the sampled loop; the reference combines columns 2..6.
CHANNELS = {
    "link_disturbance_to_error": (1, 1),
    "motor_disturbance_to_error": (1, 0),
    "reference_to_output": (0, 2),
    "link_estimate_over_disturbance": (3, 1),
    "motor_estimate_over_disturbance": (2, 0),
}


def rel(a, b, floor=0.0):
    a, b = np.asarray(a, float), np.asarray(b, float)
    return float(np.max(np.abs(a - b) / np.maximum(np.abs(b), floor)))


def response(H, name, w):
    o, i = CHANNELS[name]
    if name != "reference_to_output":
        return H[o, i, :]
    jw = 1j * w
    return sum(H[o, i + d, :] * jw**d for d in range(5))


def bode_case(label, args):
    j = sea("bode", *args, "--json", "--matrices", "--points", "80")
    w = np.array(j["frequencies_rad_s"])
    for law, mats in j["matrices"].items():
        M, B, C, D = (np.array(mats[x]) for x in "MBCD")
        ts = mats["ts_s"]
        aug = np.zeros((6, 6))
        aug[:4, :4], aug[:4, 4:] = A, E
        gam_d = linalg.expm(aug * ts)[:4, 4:]
        check(f"{label} {law}: plant disturbance input = scipy ZOH", rel(B[:4, :2], gam_d, 1e-300) < 1e-9 or
              np.max(np.abs(B[:4, :2] - gam_d)) < 1e-12 * np.max(np.abs(gam_d)),
              f"max |diff| {np.max(np.abs(B[:4, :2] - gam_d)):.2e}")
        sys_ = control.StateSpace(M, B, C, D, ts)
        H = np.asarray(sys_(np.exp(1j * w * ts), squeeze=False))
        for name, r in j["responses"].items():
            h = response(H, name, w)
            mag = np.abs(h)
            ph = np.degrees(np.unwrap(np.angle(h)))
            got = r[law]
            em = rel(got["magnitude"], mag)
            ep = rel(got["phase_deg"], ph, 1.0)
            check(f"{label} {law} {name}", em < RTOL and ep < RTOL,
                  f"magnitude rel {em:.1e}, phase rel {ep:.1e} ({len(w)} frequencies, "
                  f"|H| {mag.min():.2e}..{mag.max():.2e})")


def spectral_radius(args):
    j = sea("bode", *args, "--json", "--matrices", "--points", "2", "--law", LAW_OF[tuple(args)])
    M = np.array(next(iter(j["matrices"].values()))["M"])
    return float(np.max(np.abs(linalg.eigvals(M)))), M


LAW_OF = {}


def locus_case(label, args, g_from, g_to, law):
    j = sea("locus", *args, "--json", "--law", law, "--from", str(g_from), "--to", str(g_to),
            "--points", "60")[law]
    # Eigenvalues at one grid point against numpy on the same matrix.
    p = j["points"][len(j["points"]) // 2]
    a = [*args, "--dob-bandwidth", repr(p["g_rad_s"])]
    LAW_OF[tuple(a)] = law
    rho, M = spectral_radius(a)
    ev = np.sort_complex(linalg.eigvals(M))
    got = np.sort_complex(np.array([complex(re, im) for re, im in p["eigenvalues"]]))
    # Repeated eigenvalues (the observer's triple poles at exp(-g Ts)) are determined only to
    # about eps^(1/3) by any eigen-solver, so the set is compared to 1e-5; the spectral radius
    # (what decides stability) to 1e-9 relative.
    check(f"{label} {law} locus eigenvalues at g = {p['g_rad_s']:.1f}", np.max(np.abs(ev - got)) < 1e-5,
          f"max |diff| {np.max(np.abs(ev - got)):.1e} over {len(ev)} eigenvalues")
    check(f"{label} {law} locus spectral radius at g = {p['g_rad_s']:.1f}",
          abs(rho - p["spectral_radius"]) < RTOL * rho,
          f"numpy {rho:.12f}, sea {p['spectral_radius']:.12f}")
    if not j["crossings"]:
        check(f"{label} {law} no crossing", all(q["spectral_radius"] < 1 for q in j["points"]) or
              all(q["spectral_radius"] >= 1 for q in j["points"]), "stability constant over the grid")
    for c in j["crossings"]:
        g = c["g_rad_s"]
        below = [*args, "--dob-bandwidth", repr(g * (1 - 1e-4))]
        above = [*args, "--dob-bandwidth", repr(g * (1 + 1e-4))]
        LAW_OF[tuple(below)] = LAW_OF[tuple(above)] = law
        rb, _ = spectral_radius(below)
        ra, _ = spectral_radius(above)
        want = (rb < 1 < ra) if c["loses_stability"] else (ra < 1 < rb)
        check(f"{label} {law} crossing at g = {g:.3f}", want,
              f"numpy spectral radius {rb:.8f} at -0.01 %, {ra:.8f} at +0.01 %")


bode_case("fig4", ["fig4"])
bode_case("fig6-1hz paper observer g=250", ["fig6-1hz", "--observer", "paper", "--dob-bandwidth", "250"])
bode_case("fig4 encoder observer, complex poles", ["fig4", "--observer", "encoder",
                                                   "--poles=-120+40j,-120-40j,-90,-150"])
locus_case("fig4 paper observer", ["fig4", "--observer", "paper"], 50.0, 1000.0, "prc")
locus_case("fig4 digital observer", ["fig4"], 100.0, 5000.0, "prc")

finish()
