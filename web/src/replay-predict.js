// The replay's prediction: the recorded run's experiment (its JSON's `experiment_json`, overrides
// applied) with the controller settings the user chose, checked as the simulation tab checks a
// change (the field, then the whole experiment with `validate`, then the sampled loop with
// `stability`), and simulated by the lab module (sea-core in wasm) up to the recording's last
// sample, in slices so that the page stays responsive. Kept as typed arrays of REPLAY_COLUMNS.
import { CONTROL } from './config.js';
import { REPLAY_COLUMNS } from './replay-data.js';

const STEP_MAX = 4096; // samples per Lab.step call (sea-wasm's MAX_BATCH)

/** A setting refused for the prediction: `field` is the form's key (law, poles, g). */
export class SettingError extends Error {
  constructor(field, message) {
    super(message);
    this.field = field;
  }
}

/** Which of the replay's fields a loader error path names (else the whole form). */
function fieldOf(msg) {
  if (/controller\.poles/.test(msg)) return 'poles';
  if (/dob_bandwidth/.test(msg)) return 'g';
  if (/controller\.law/.test(msg)) return 'law';
  return 'form';
}

/**
 * The run's experiment with `settings` ({law, poles: text, g: text}) applied; throws a
 * SettingError naming the field. `validate` and `stability` are the lab module's.
 */
export function withSettings(experiment, settings, { validate, stability }) {
  const e = structuredClone(experiment);
  if (!['prc', 'dfc'].includes(settings.law)) throw new SettingError('law', 'PRC or DFC');
  e.controller.law = settings.law;
  for (const key of ['poles', 'g'])
    try {
      CONTROL[key].set(e, String(settings[key]));
    } catch (err) {
      throw new SettingError(key, err.message);
    }
  let checked;
  try {
    checked = JSON.parse(validate(JSON.stringify(e)));
  } catch (err) {
    throw new SettingError(fieldOf(err.message), err.message);
  }
  const a = JSON.parse(stability(JSON.stringify(checked)));
  if (!a.stable)
    throw new SettingError(
      'form',
      `the sampled loop is unstable with these settings (spectral radius ${a.spectral_radius.toFixed(5)}): not predicted`,
    );
  return checked;
}

/** The form's text of an experiment's controller: {law, poles, g}. */
export function settingsOf(experiment) {
  return {
    law: experiment.controller.law,
    poles: CONTROL.poles.get(experiment),
    g: CONTROL.g.get(experiment),
  };
}

/**
 * Simulates `experiment` for `samples` samples (at most its duration) with `Lab`; resolves to
 * `{rows, cols}` (REPLAY_COLUMNS, row k = sample k), or null if `cancelled()` turns true between
 * slices. `FIELDS` maps column names to the lab's row layout of `NF` values.
 */
export async function predict(Lab, experiment, samples, { FIELDS, NF, cancelled = () => false }) {
  const lab = new Lab(JSON.stringify({ ...experiment, history_s: 1 }));
  try {
    const total = Math.min(samples, lab.totalSamples());
    const cols = REPLAY_COLUMNS.map(() => new Float64Array(total));
    const at = REPLAY_COLUMNS.map((n) => FIELDS[n]);
    let done = 0;
    while (done < total) {
      const got = lab.step(Math.min(STEP_MAX, total - done));
      if (got === 0) break;
      const b = lab.batch('0');
      for (let j = 0; j < got; j++) for (let c = 0; c < at.length; c++) cols[c][done + j] = b[j * NF + at[c]];
      done += got;
      // one slice per task: a 120 000-sample run is 30 slices, each a few ms
      await new Promise((r) => setTimeout(r, 0));
      if (cancelled()) return null;
    }
    return {
      rows: done,
      cols: Object.fromEntries(REPLAY_COLUMNS.map((n, c) => [n, cols[c].subarray(0, done)])),
      diverged: lab.diverged('0'),
    };
  } finally {
    lab.free();
  }
}
