// Offline support: network first (so a rebuilt lab is picked up at once), the cache when offline.
const CACHE = 'sea-lab-v11';
const CORE = [
  './',
  'index.html',
  'app.js',
  'config.js',
  'plots.js',
  'drawing.js',
  'rig.js',
  'ident.js',
  'rig-runs.js',
  'style.css',
  'state.js',
  'lab-binding.js',
  'plot-extra.js',
  'plot-tools.js',
  'plot-style.js',
  'plot-envelope.js',
  'plot-defs.js',
  'plot-cursors.js',
  'plot-files.js',
  'plot-sweep.js',
  'design.js',
  'design-export.js',
  'design-margins.js',
  'design-axes.js',
  'design-plots.js',
  'design-locus.js',
  'design.css',
  'legible.js',
  'robust.js',
  'robust-form.js',
  'robust-url.js',
  'robust-pool.js',
  'robust-files.js',
  'robust-heatmap.js',
  'robust-mc.js',
  'robust-summary.js',
  'robust-util.js',
  'robust-worker.js',
  'robust.css',
  'pool.js',
  'pool-model.js',
  'pool-net.js',
  'pool-book.js',
  'pool-admin.js',
  'pool.css',
  'replay.js',
  'replay-data.js',
  'replay-plot.js',
  'replay-predict.js',
  'replay.css',
  'vendor/uPlot.esm.js',
  'vendor/uPlot.min.css',
  'pkg/sea_wasm.js',
  'pkg/sea_wasm_bg.wasm',
  'pkg-tools/sea_wasm.js',
  'pkg-tools/sea_wasm_bg.wasm',
];

self.addEventListener('install', (ev) => {
  ev.waitUntil(
    caches
      .open(CACHE)
      .then((c) => c.addAll(CORE))
      .then(() => self.skipWaiting()),
  );
});
self.addEventListener('activate', (ev) => {
  ev.waitUntil(
    caches
      .keys()
      .then((ks) => Promise.all(ks.filter((k) => k !== CACHE).map((k) => caches.delete(k))))
      .then(() => self.clients.claim()),
  );
});
self.addEventListener('fetch', (ev) => {
  const req = ev.request;
  const u = new URL(req.url);
  if (req.method !== 'GET' || u.origin !== self.location.origin) return;
  if (/\/(api|ws)\//.test(u.pathname)) return; // the server's live API is never cached

  ev.respondWith(
    fetch(req)
      .then((res) => {
        if (res.ok) {
          const copy = res.clone();
          caches.open(CACHE).then((c) => c.put(req, copy));
        }
        return res;
      })
      .catch(() => caches.match(req, { ignoreSearch: true }).then((r) => r || Promise.reject(new Error('offline')))),
  );
});
