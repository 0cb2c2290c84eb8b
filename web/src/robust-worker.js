// One web worker of the Robustness view (robust.js): its own wasm instance computes the cells it
// is handed (sea-core's map::grid_cell through MapJob.compute) and posts back their values (a
// transferred Float64Array) and their lines of the sea-map/1 file. Nothing is computed here.
import init, { MapJob } from './pkg-tools/sea_wasm.js'; // the tools module (feature `tools`)

const ready = init();
let job = null;

self.onmessage = async (ev) => {
  const m = ev.data;
  try {
    await ready;
    if (m.type === 'job') {
      job?.free();
      job = new MapJob(m.experiment, m.spec);
      self.postMessage({ type: 'ready' });
    } else if (m.type === 'cells') {
      if (!job) throw new Error('no map job');
      const c = job.compute(m.from, m.to);
      const values = c.values;
      const lines = c.lines;
      c.free();
      self.postMessage({ type: 'cells', from: m.from, to: m.to, values, lines }, [values.buffer]);
    }
  } catch (err) {
    self.postMessage({ type: 'error', message: String(err?.message || err) });
  }
};
