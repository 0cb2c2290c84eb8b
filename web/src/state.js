// The page's mutable state, in one place (app.js and its helpers read and write it here, nowhere
// else): `st` the settings of the run (what the link carries), `run` the current run (the wasm
// Lab, its plots and twins, the frame loop's clocks and marks), `ui` the mounted views.

/** Settings: the experiment, the lab options, view options, and what the form refused. */
export const st = {
  base: 'fig4',
  custom: null,
  baseExp: null,
  baseCompare: true,
  exp: null,
  lab: { compare: true },
  speed: '1',
  window: 'run',
  anyway: false,
  running: false,
  unstable: false,
  analysis: null,
  free: false,
  linkBad: [],
  exporting: false,
};

/** The current run: replaced by restart() (app.js). */
export const run = {
  lab: null, // the wasm Lab (lab-binding.js steps it)
  plots: null, // its Plots (plots.js)
  plotOpts: null, // what those Plots were built with (a rebuild keeps it)
  twins: [], // the Lab's twin labels
  drawn: [], // the twins the drawing shows (at most two)
  stepRec: null, // the step response being recorded for the metrics table
  acc: 0,
  lastFrame: 0,
  lastPlot: 0, // frame loop: samples owed, last frame, last plot redraw (ms)
  doneShown: false,
  readyMark: false,
  movingMark: false,
  scanGen: 0, // the latest stable-bandwidth scan asked for (older ones are dropped)
};

/** The views mounted on the page. */
export const ui = {
  drawing: null, // the SEA (drawing.js)
  plotTools: null, // the bar above the plots (plot-tools.js)
  design: null, // the design view (design.js), once the tools module is loaded
  rig: null,
  rigShown: false, // the Rig tab (rig.js), when sea-server serves the page
};
