// "Export": a python-control script that builds the design shown in the page from the design
// alone (model, poles, g, Ts, law, observer, velocity source, gain design): the plant, K
// (python-control's acker), the ZOH model, and the controller as sea-core runs it (velocity filter,
// disturbance observer, flatness references), from which it reads the sampled closed loop the way
// sea_core::analysis::sampled_loop does. So `g = ...` at the top of the script can be changed and the
// script gives that g's loop. It checks itself against the page's numbers (K; the spectral radii
// while g is the page's), computes the Bode curve selected in the page (PRC and DFC) and prints
// everything as JSON.

const num = (v) => (Number.isFinite(v) ? (Object.is(v, -0) ? '0.0' : String(v)) : 'float("nan")');
const pole = (p) => (p.im ? `complex(${num(p.re)}, ${num(p.im)})` : num(p.re));
/** A list of numbers, `per` a line, indented for a Python literal. */
const list = (v, per = 4) => {
  const rows = [];
  for (let i = 0; i < v.length; i += per)
    rows.push(
      `    ${v
        .slice(i, i + per)
        .map(num)
        .join(', ')},`,
    );
  return `[\n${rows.join('\n')}\n]`;
};
const poleText = (p) => (p.im ? `${p.re}${p.im < 0 ? '-' : '+'}${Math.abs(p.im)}j` : String(p.re));

// The responses of the Bode plot: [output row, input column] of the loop
// (sea_core::analysis::SampledLoop; the reference is inputs 2..6, the sinusoid and its four
// derivatives, combined with (jw)^k).
export const RESPONSE_CHANNELS = {
  link_disturbance_to_error: [1, 1],
  motor_disturbance_to_error: [1, 0],
  reference_to_output: [0, 2],
  link_estimate_over_disturbance: [3, 1],
  motor_estimate_over_disturbance: [2, 0],
};

// The script's body: the same for every design (the design is the dict above it).
const BODY = `m1, m2, k, b1, b2 = (DESIGN["nominal"][x] for x in ("m1", "m2", "k", "b1", "b2"))
Ts = DESIGN["ts_s"]
A = np.array([[0, 1, 0, 0], [-k / m1, -b1 / m1, k / m1, 0], [0, 0, 0, 1], [k / m2, 0, -k / m2, -b2 / m2]])
B = np.array([[0], [1 / m1], [0], [0]])
E = np.array([[0, 0], [-1 / m1, 0], [0, 0], [0, -1 / m2]])  # disturbance torques [tau_m, tau_mis]


def zoh(a, b, ts):
    """Exact zero-order-hold discretisation (sea_core::linalg::zoh): expm of [[a, b], [0, 0]] ts."""
    n, m = b.shape
    aug = np.zeros((n + m, n + m))
    aug[:n, :n], aug[:n, n:] = a, b
    e = linalg.expm(aug * ts)
    return e[:n, :n], e[:n, n:]


def observer_gain(f, h, z_poles):
    """Predictor-corrector gain L with eig(F - L h F) = z_poles (sea_core::gains::observer_gain_discrete)."""
    return np.asarray(control.acker(f.T, (f.T @ h).reshape(-1, 1), z_poles)).ravel()


# Zero-order-hold model of the plant, inputs [u, tau_m, tau_mis] (sea_core::model::Params::discretize).
Phi, Gam = zoh(A, np.hstack([B, E]), Ts)
gam_u, gam_d = Gam[:, 0], Gam[:, 1:]
poles = DESIGN["poles"]
if DESIGN["gain_design"] == "discrete":
    K = np.asarray(control.acker(Phi, gam_u.reshape(4, 1), np.exp(np.array(poles) * Ts))).ravel()
else:
    K = np.asarray(control.acker(A, B, poles)).ravel()  # the paper's continuous Ackermann design
sf_poles = np.log(np.linalg.eigvals(Phi - np.outer(gam_u, K)).astype(complex)) / Ts


# The controller as sea-core runs it (crates/core/src/{controller,observer,velocity,flatness}.rs),
# position mode, saturation lifted: every piece is linear, with its state as a numpy vector.
class FilteredDifference:  # velocity from positions: v = a v + (1 - a)/Ts (q - q_prev); state [q_prev, v]
    def __init__(s, bw):
        s.a = np.exp(-bw * Ts)
        s.gain = (1 - s.a) / Ts
        s.n = 2

    def update(s, st, q):
        v = s.a * st[1] + s.gain * (q - st[0])
        return np.array([q, v]), v


class PaperDob:  # eq. 11-13, per channel z' = M z + N [f, x] held over the sample; state [z0..z3, x_prev]
    def __init__(s, g):
        s.l = l = np.array([3 * g, 3 * g**2, g**3])
        mm = np.array([[-l[0], 1, 0], [-l[1], 0, 1], [-l[2], 0, 0]])
        nn = np.array([[l[0], l[0] ** 2 - l[1]], [l[1], l[1] * l[0] - l[2]], [l[2], l[2] * l[0]]])
        s.phi, s.gam = zoh(mm, nn, Ts)
        s.n = 16

    def update(s, st, x, u_prev):
        z, x_prev = st[:12].reshape(4, 3), st[12:]
        f = A @ x_prev + B[:, 0] * u_prev
        z = np.array([s.phi @ z[i] + s.gam @ np.array([f[i], x_prev[i]]) for i in range(4)])
        est = lambda ch, m: m * (z[ch] - s.l * x[ch])
        return np.concatenate([z.ravel(), x]), est(1, m1), est(3, m2), None


# The digital DOb: d = Gamma_d^+ (x - Phi x_prev - Gamma u_prev), the disturbance over the last sample,
# tracked with its two derivatives by a predictor-corrector with three poles at exp(-g Ts).
class DigitalDob:  # state [xi_m (3), xi_mis (3), x_prev (4)]
    def __init__(s, g):
        s.pinv = np.linalg.inv(gam_d.T @ gam_d) @ gam_d.T
        s.f = np.array([[1, Ts, Ts**2 / 2], [0, 1, Ts], [0, 0, 1]])
        s.h = np.array([1, -Ts / 2, Ts**2 / 6])  # the mean of d over the last sample
        s.l = observer_gain(s.f, s.h, [np.exp(-g * Ts)] * 3)
        s.n = 10

    def update(s, st, x, u_prev):
        xi, x_prev = st[:6].reshape(2, 3), st[6:]
        d = s.pinv @ (x - Phi @ x_prev - gam_u * u_prev)
        new = []
        for c in range(2):
            pred = s.f @ xi[c]
            new.append(pred + s.l * (d[c] - s.h @ pred))
        return np.concatenate([new[0], new[1], x]), new[0], new[1], None


class Eso:  # one side's extended-state observer on [q, q', tau, tau', tau'']
    def __init__(s, m, b, c, g, gv):
        a = np.zeros((5, 5))
        a[0, 1], a[1, 0], a[1, 1], a[1, 2], a[2, 3], a[3, 4] = 1, -k / m, -b / m, -1 / m, 1, 1
        bm = np.zeros((5, 2))
        bm[1, 0], bm[1, 1] = c / m, k / m
        s.phi, s.gam = zoh(a, bm, Ts)
        zg, zv = np.exp(-g * Ts), np.exp(-max(g, gv) * Ts)
        # Poles placed in sample-scaled coordinates (well conditioned), as sea-core does.
        scale = np.array([1, 1 / Ts, m / Ts**2, m / Ts**3, m / Ts**4])
        phis = s.phi * scale[None, :] / scale[:, None]
        s.gain = observer_gain(phis, np.eye(5)[0], [zv, zv, zg, zg, zg]) * scale

    def update(s, st, q, w):
        pred = s.phi @ st + s.gam @ w
        return pred + s.gain * (q - pred[0])


class EncoderDob:  # positions only: one Eso per side; state [motor Eso, link Eso, q_prev (2)]
    def __init__(s, g, gv):
        s.motor, s.link = Eso(m1, b1, 1.0, g, gv), Eso(m2, b2, 0.0, g, gv)
        s.n = 12

    def update(s, st, x, u_prev):
        q1m, q2m = 0.5 * (st[10] + x[0]), 0.5 * (st[11] + x[2])
        mo = s.motor.update(st[:5], x[0], np.array([u_prev, q2m]))
        li = s.link.update(st[5:10], x[2], np.array([0.0, q1m]))
        return np.concatenate([mo, li, [x[0], x[2]]]), mo[2:], li[2:], (mo[1], li[1])


vel = DESIGN["velocity"]
bw = vel["bandwidth_rad_s"] if vel["kind"] == "filtered_difference" else 2000.0
OBSERVERS = {"paper": lambda: PaperDob(g), "digital": lambda: DigitalDob(g), "encoder": lambda: EncoderDob(g, bw)}
fd = FilteredDifference(bw)
obs = OBSERVERS[DESIGN["observer"]]()
u_coef = [m1 * m2, m1 * b2 + m2 * b1, b1 * b2 + k * (m1 + m2), k * (b1 + b2)]
est_gain = [1 + K[0] / k, b1 / k + K[1] / k, m1 / k]  # how tau_mis, tau_mis', tau_mis'' enter u (eq. 33-34)


def step(law, x, cs, r):
    """One Controller::step: plant state x, controller state cs, reference r (q2_des and 4 derivatives)
    -> (next controller state, u, outputs [q2, error, tau_m estimate, tau_mis estimate, u])."""
    v1s, v1 = fd.update(cs[0:2], x[0])
    v2s, v2 = fd.update(cs[2:4], x[2])
    no = obs.n
    dq1, dq2 = (x[1], x[3]) if vel["kind"] == "measured" else (v1, v2)
    xs = np.array([x[0], dq1, x[2], dq2])
    ost, tm, tmis, velocity = obs.update(cs[4 : 4 + no], xs, cs[6 + no])
    if velocity is not None:
        xs[1], xs[3] = velocity
    used_m, used_mis = (tm, tmis) if law == "prc" else (np.zeros(3), np.zeros(3))
    y = np.asarray(r) / k  # position mode: the flat output is q2_des / k
    x_ref = np.array([m2 * y[2] + b2 * y[1] + k * y[0], m2 * y[3] + b2 * y[2] + k * y[1], k * y[0], k * y[1]])
    u_ref = u_coef[0] * y[4] + u_coef[1] * y[3] + u_coef[2] * y[2] + u_coef[3] * y[1]
    u = u_ref + K @ (x_ref - xs) + used_m[0] + est_gain[0] * used_mis[0] + est_gain[1] * used_mis[1]
    u += est_gain[2] * used_mis[2]
    cs_next = np.concatenate([v1s, v2s, ost, [y[0], y[1], u]])
    return cs_next, u, np.array([x[2], x[2] - r[0], tm[0], tmis[0], u])


def sampled_loop(law):
    """The sampled closed loop read off step() by unit perturbations (sea_core::analysis::sampled_loop):
    z[k+1] = M z[k] + Bw w[k], y[k] = C z[k] + D w[k]; z = [plant x, controller state],
    w = [tau_m, tau_mis, q2_des and 4 derivatives], y = [q2, error, tau_m est., tau_mis est., u]."""
    n = 4 + 4 + obs.n + 3
    M, Bw, C, D = np.zeros((n, n)), np.zeros((n, 7)), np.zeros((5, n)), np.zeros((5, 7))
    for j in range(n + 5):
        z, r = np.zeros(n), np.zeros(5)
        if j < n:
            z[j] = 1.0
        else:
            r[j - n] = 1.0
        cs, u, y = step(law, z[:4], z[4:], r)
        col = np.concatenate([Phi @ z[:4] + gam_u * u, cs])
        if j < n:
            M[:, j], C[:, j] = col, y
        else:
            Bw[:, 2 + j - n], D[:, 2 + j - n] = col, y
    Bw[:4, :2] = gam_d
    return M, Bw, C, D


def dominant(M):
    """The spectral radius and how many eigenvalues sit with the dominant one (within 1 % of it)."""
    ev = np.linalg.eigvals(M)
    top = ev[np.argmax(np.abs(ev))]
    return float(np.max(np.abs(ev))), int(np.sum(np.abs(ev - top) < 0.01 * abs(top)))


out = {
    "dob_bandwidth_rad_s": g,
    "K": K.tolist(),
    "state_feedback_sampled_poles": [[p.real, p.imag] for p in sorted(sf_poles, key=lambda p: (p.real, p.imag))],
    "frequencies_rad_s": w.tolist(),
    "response": RESPONSE,
    RESPONSE: {},
    "spectral_radius": {},
    "checked": [],
}
row, col = RESPONSES[RESPONSE]
cols = list(range(col, col + 5)) if RESPONSE == "reference_to_output" else [col]
cluster = {}
for law in ("prc", "dfc"):
    M, Bw, C, D = sampled_loop(law)
    sys_ = control.ss(M, Bw[:, cols], C[row : row + 1, :], D[row : row + 1, cols], Ts)
    Hk = np.asarray(sys_(np.exp(1j * w * Ts))).reshape(len(cols), len(w))
    H = sum(Hk[j] * (1j * w) ** j for j in range(len(cols)))  # the reference's derivatives (jw)^k
    out[RESPONSE][law] = {"magnitude": np.abs(H).tolist(), "phase_deg": np.degrees(np.unwrap(np.angle(H))).tolist()}
    out["spectral_radius"][law], cluster[law] = dominant(M)

# The check against the page (sea-core compiled to WebAssembly): K always (it does not depend on g),
# the spectral radii when g is the page's. A dominant eigenvalue of multiplicity m (e.g. four design
# poles at -100 with the discrete gain design) moves with the m-th root of a rounding difference, so
# its tolerance is (1e-13)^(1/m): 1e-9 relative for a simple one.
kerr = np.max(np.abs(K - np.array(PAGE["K"]))) / np.max(np.abs(PAGE["K"]))
assert kerr < 1e-9, f"K {K.tolist()} differs from the page's {PAGE['K']} ({kerr:.1e} relative)"
out["checked"].append("K")
if g == PAGE["dob_bandwidth_rad_s"]:
    for law, rho in PAGE["spectral_radius"].items():
        tol = max(1e-9, 1e-13 ** (1 / cluster[law]))
        err = abs(out["spectral_radius"][law] - rho) / rho
        assert err < tol, f"{law}: spectral radius {out['spectral_radius'][law]} vs the page's {rho} ({err:.1e})"
        out["checked"].append(f"spectral_radius.{law}")
print(json.dumps(out))

if "--plot" in sys.argv:
    import matplotlib.pyplot as plt

    fig, (a1, a2) = plt.subplots(2, 1, sharex=True)
    for law, r in out[RESPONSE].items():
        a1.semilogx(w, 20 * np.log10(r["magnitude"]), label=law.upper())
        a2.semilogx(w, r["phase_deg"], label=law.upper())
    a1.set_ylabel(f"|{RESPONSE}| (dB)")
    a2.set_ylabel("phase (deg)")
    a2.set_xlabel("w (rad/s)")
    a1.set_title(f"g = {g} rad/s")
    a1.legend()
    plt.show()
`;

/**
 * The script text. `loop` is `designLoop(config)` (K and the design's parameters), `view` the
 * current `designView` result (its frequency grid and spectral radii), `controller` the lab's
 * controller config (law, velocity source), `response` the Bode response selected in the page.
 */
export function pythonScript(loop, view, controller, response = 'link_disturbance_to_error') {
  const n = loop.nominal;
  if (!RESPONSE_CHANNELS[response]) response = 'link_disturbance_to_error';
  const v = controller.velocity ?? { kind: 'filtered_difference', bandwidth_rad_s: 1000 };
  const velocity =
    v.kind === 'measured'
      ? '{"kind": "measured"}'
      : `{"kind": "filtered_difference", "bandwidth_rad_s": ${num(v.bandwidth_rad_s)}}`;
  const rho = (law) => num(view.sampled[law].spectral_radius);
  const channels = Object.entries(RESPONSE_CHANNELS).map(([k, [o, i]]) => `    "${k}": (${o}, ${i}),`);
  return `#!/usr/bin/env python3
"""sea-lab design export (generated by the page's design view).

Scenario ${loop.scenario} (${controller.law ?? 'prc'} in the lab): the ${loop.observer} observer at
DOb bandwidth ${loop.dob_bandwidth_rad_s} rad/s, Ts = ${loop.ts_s} s, design poles ${loop.poles.map(poleText).join(', ')}
(${loop.gain_design} gain design).

Built here from the design below, nothing else: the model (paper eq. 1-4), K, the ZOH model and the
controller as sea-core runs it (velocity filter, disturbance observer, flatness references, state
feedback; crates/core/src/{controller,observer,velocity,flatness}.rs), position mode, saturation
lifted. The sampled closed loop is read off that controller by unit perturbations, as
sea_core::analysis::sampled_loop does. Change g (or anything in DESIGN) and run again for that
design's loop. Prints JSON: K, the sampled poles, the spectral radii, and |H|, phase of the response
selected in the page (RESPONSE below; any of RESPONSES as the first argument) for PRC and DFC on
the page's frequency grid. Checks K against the page, and the spectral radii while g is the page's.
Needs numpy, scipy and python-control (pip install control). With --plot (and matplotlib) it also
draws the Bode curve.
"""
import json
import sys

import control
import numpy as np
from scipy import linalg

g = ${num(loop.dob_bandwidth_rad_s)}  # DOb bandwidth g (triple observer pole at -g), rad/s: change it and run again

# The design as the page shows it (without g, above).
DESIGN = {
    "scenario": ${JSON.stringify(loop.scenario)},
    "law": ${JSON.stringify(controller.law ?? 'prc')},  # the lab's law; both are computed
    "observer": ${JSON.stringify(loop.observer)},  # paper, digital or encoder
    "gain_design": ${JSON.stringify(loop.gain_design)},  # continuous (the paper's) or discrete
    "poles": [${loop.poles.map(pole).join(', ')}],  # design poles, rad/s
    "ts_s": ${num(loop.ts_s)},
    "velocity": ${velocity},
    "nominal": {"m1": ${num(n.m1)}, "m2": ${num(n.m2)}, "k": ${num(n.k)}, "b1": ${num(n.b1)}, "b2": ${num(n.b2)}},
}
# What the page computed for this design (sea-core in WebAssembly), for the check at the end.
PAGE = {
    "dob_bandwidth_rad_s": ${num(loop.dob_bandwidth_rad_s)},
    "K": [${loop.K.map(num).join(', ')}],
    "spectral_radius": {"prc": ${rho('prc')}, "dfc": ${rho('dfc')}},
}
# response name -> (output row, input column) of the loop; the reference is inputs 2..6 (its derivatives)
RESPONSES = {
${channels.join('\n')}
}
RESPONSE = "${response}"
if len(sys.argv) > 1 and sys.argv[1] in RESPONSES:
    RESPONSE = sys.argv[1]
w = np.array(${list(view.frequencies_rad_s)})

${BODY}`;
}
