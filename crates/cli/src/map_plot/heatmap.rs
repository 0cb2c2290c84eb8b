//! The heat map of a grid map, written as SVG text.
//!
//! Not drawn with plotters like the other figures, for two things its SVG backend cannot
//! express: a `<title>` per cell (the tooltip with the cell's factors, verdict and value that
//! the tests and a reader of the figure use) and a `<pattern>` fill (the hatching of diverged
//! cells).

use super::{cell_index, layout, metric_unit, tick};
use anyhow::Result;
use sea_core::map::{self, Cell, GridSpec, Verdict};

/// The heat map of a grid: one panel per law side by side, one row per slice, on one log colour
/// scale spanning every computed cell whose run did not diverge; diverged cells hatched, missing
/// cells (a shard, an interrupted run) plain grey, in every panel the boundary of the cells
/// whose verdict is stable (`Cell::verdict` for a reference of span `span`: bounded, linearised
/// loop stable, tracking) and that of the linearised loop alone, one colour bar.
#[allow(clippy::too_many_arguments)]
pub fn heatmap_svg(
    name: &str,
    force: bool,
    span: f64,
    g: &GridSpec,
    cells: &[Cell],
    metric: &str,
    slice: Option<&str>,
) -> Result<String> {
    let lay = layout(g, slice)?;
    let mut by_index: Vec<Option<&Cell>> = vec![None; g.cell_count()];
    for c in cells {
        if let Some(slot) = by_index.get_mut(c.index) {
            *slot = Some(c);
        }
    }
    let missing = by_index.iter().filter(|c| c.is_none()).count();
    let ax = &g.axes[lay.x];
    let ay = lay.y.map(|y| &g.axes[y]);
    let nx = ax.values.len();
    let ny = ay.map_or(1, |a| a.values.len());
    let rows: Vec<Option<(usize, usize)>> = match &lay.slices {
        None => vec![None],
        Some((s, vals)) => vals.iter().map(|&v| Some((*s, v))).collect(),
    };
    // Panel size: a strip for one axis, smaller panels for small multiples.
    let (pw0, ph0) = match (ay, rows.len()) {
        (None, 1) => (360.0, 90.0),
        (None, _) => (300.0, 70.0),
        (Some(_), 1) => (360.0, 300.0),
        (Some(_), _) => (300.0, 220.0),
    };
    let (cw, ch) = ((pw0 / nx as f64).max(4.0), (ph0 / ny as f64).max(4.0));
    let (pw, ph) = (cw * nx as f64, ch * ny as f64);
    let (left, top, gap, row_gap) = (80.0, 78.0, 80.0, 70.0);
    let bar_x = left + g.laws.len() as f64 * (pw + gap) - 10.0;
    let width = bar_x + 130.0;
    // The colour bar is at least 160 px tall, beside the first row.
    let bh = ph.max(160.0);
    let height = (top + rows.len() as f64 * (ph + row_gap) - row_gap + 56.0).max(top + bh + 20.0);
    let value = |c: &Cell| {
        map::metric(&c.metrics, metric)
            .filter(|v| c.metrics.stable && *v > 0.0 && v.is_finite())
            .map(f64::log10)
    };
    let (lo, hi) = cells
        .iter()
        .filter_map(value)
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
            (a.min(v), b.max(v))
        });
    let decades = if hi > lo { hi - lo } else { 1.0 };
    let unit = metric_unit(force, metric);
    let partial = if missing > 0 {
        format!(
            "; PARTIAL: {missing} of {} cells not computed (grey)",
            g.cell_count()
        )
    } else {
        String::new()
    };
    let mut s = format!(
        "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{width:.0}\" height=\"{height:.0}\" font-family=\"sans-serif\" font-size=\"12\" shape-rendering=\"crispEdges\">\n\
         <defs><pattern id=\"hatch\" width=\"6\" height=\"6\" patternUnits=\"userSpaceOnUse\" patternTransform=\"rotate(45)\">\
         <rect width=\"6\" height=\"6\" fill=\"#ccc\"/><line x1=\"0\" y1=\"0\" x2=\"0\" y2=\"6\" stroke=\"#888\" stroke-width=\"2\"/></pattern></defs>\n\
         <rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n\
         <text x=\"{left}\" y=\"20\" font-size=\"15\">{} — {} ({unit}), log colour scale{}</text>\n",
        xml(name),
        xml(metric),
        xml(&partial)
    );
    // The key: what hatching, grey and the two boundary lines mean.
    let ky = 38.0;
    let mut kx = left;
    let key = |s: &mut String, kx: &mut f64, swatch: &str, label: &str| {
        s.push_str(swatch);
        s.push_str(&format!(
            "<text x=\"{:.1}\" y=\"{:.1}\">{label}</text>\n",
            *kx + 22.0,
            ky + 4.0
        ));
        *kx += 34.0 + 5.6 * label.chars().count() as f64;
    };
    let sw = format!("<rect class=\"key\" x=\"{kx:.1}\" y=\"{:.1}\" width=\"16\" height=\"10\" fill=\"url(#hatch)\" stroke=\"#666\"/>\n", ky - 5.0);
    key(&mut s, &mut kx, &sw, "diverged");
    let sw = format!("<rect class=\"key\" x=\"{kx:.1}\" y=\"{:.1}\" width=\"16\" height=\"10\" fill=\"#bdbdbd\" stroke=\"#666\"/>\n", ky - 5.0);
    key(&mut s, &mut kx, &sw, "not computed");
    let sw = format!("<path d=\"M{kx:.1} {ky:.1}h16\" stroke=\"black\" stroke-width=\"3\"/>\n");
    key(&mut s, &mut kx, &sw, "boundary of the stable verdict");
    let sw = format!(
        "<path d=\"M{kx:.1} {ky:.1}h16\" stroke=\"#d62728\" stroke-width=\"2\" stroke-dasharray=\"5 3\"/>\n"
    );
    key(&mut s, &mut kx, &sw, "boundary of the linearised loop");
    for (ri, row) in rows.iter().enumerate() {
        let y0 = top + ri as f64 * (ph + row_gap);
        for (li, law) in g.laws.iter().enumerate() {
            let x0 = left + li as f64 * (pw + gap);
            let title = match row {
                None => law.name().to_uppercase(),
                Some((sa, sv)) => format!(
                    "{}, {} = {}",
                    law.name().to_uppercase(),
                    g.axes[*sa].factor.name(),
                    tick(g.axes[*sa].values[*sv])
                ),
            };
            s.push_str(&format!(
                "<text class=\"panel\" x=\"{:.1}\" y=\"{:.1}\" font-size=\"14\" text-anchor=\"middle\">{}</text>\n",
                x0 + pw / 2.0,
                y0 - 8.0,
                xml(&title)
            ));
            let at = |ix: usize, iy: usize| {
                let mut k = vec![0; g.axes.len()];
                k[lay.x] = ix;
                if let Some(y) = lay.y {
                    k[y] = iy;
                }
                if let Some((sa, sv)) = row {
                    k[*sa] = *sv;
                }
                by_index[cell_index(g, li, &k)]
            };
            for ix in 0..nx {
                for iy in 0..ny {
                    let (x, y) = (x0 + ix as f64 * cw, y0 + (ny - 1 - iy) as f64 * ch);
                    let Some(c) = at(ix, iy) else {
                        s.push_str(&format!(
                            "<rect x=\"{x:.1}\" y=\"{y:.1}\" width=\"{cw:.1}\" height=\"{ch:.1}\" fill=\"#bdbdbd\"><title>not computed</title></rect>\n"
                        ));
                        continue;
                    };
                    let fill = match value(c) {
                        Some(v) => colour((v - lo) / decades),
                        None => "url(#hatch)".to_string(),
                    };
                    let scales: Vec<String> = g
                        .axes
                        .iter()
                        .zip(&c.scales)
                        .map(|(a, v)| format!("{}={v}", a.factor.name()))
                        .collect();
                    s.push_str(&format!(
                        "<rect x=\"{x:.1}\" y=\"{y:.1}\" width=\"{cw:.1}\" height=\"{ch:.1}\" fill=\"{fill}\"><title>{} {} verdict={} spectral_radius={} {}={:e}</title></rect>\n",
                        law.name(),
                        scales.join(" "),
                        c.verdict(span).name(),
                        c.spectral_radius.map_or("-".to_string(), |r| format!("{r:.6}")),
                        xml(metric),
                        map::metric(&c.metrics, metric).unwrap_or(f64::NAN)
                    ));
                }
            }
            // Boundaries: edges between a stable and a not stable neighbour, of the verdict
            // (thick black) and of the linearised mismatched loop alone (dashed red); none next
            // to a missing cell.
            let boundary = |stable: &dyn Fn(&Cell) -> Option<bool>| {
                let st = |ix: usize, iy: usize| at(ix, iy).and_then(stable);
                let mut path = String::new();
                for ix in 0..nx {
                    for iy in 0..ny {
                        let Some(here) = st(ix, iy) else {
                            continue;
                        };
                        let (x, y) = (x0 + ix as f64 * cw, y0 + (ny - 1 - iy) as f64 * ch);
                        if ix + 1 < nx && st(ix + 1, iy).is_some_and(|o| o != here) {
                            path.push_str(&format!("M{:.1} {y:.1}v{ch:.1}", x + cw));
                        }
                        if iy + 1 < ny && st(ix, iy + 1).is_some_and(|o| o != here) {
                            path.push_str(&format!("M{x:.1} {y:.1}h{cw:.1}"));
                        }
                    }
                }
                path
            };
            let run = boundary(&|c: &Cell| Some(c.verdict(span) == Verdict::Stable));
            if !run.is_empty() {
                s.push_str(&format!(
                    "<path d=\"{run}\" stroke=\"black\" stroke-width=\"3\" fill=\"none\"/>\n"
                ));
            }
            let lin = boundary(&|c: &Cell| c.linear_stable);
            if !lin.is_empty() {
                s.push_str(&format!(
                    "<path d=\"{lin}\" stroke=\"#d62728\" stroke-width=\"2\" stroke-dasharray=\"5 3\" fill=\"none\"/>\n"
                ));
            }
            s.push_str(&format!(
                "<rect x=\"{x0:.1}\" y=\"{y0:.1}\" width=\"{pw:.1}\" height=\"{ph:.1}\" fill=\"none\" stroke=\"black\"/>\n"
            ));
            // Ticks: first, middle and last value of each axis.
            for ix in ticks(nx) {
                let x = x0 + (ix as f64 + 0.5) * cw;
                s.push_str(&format!(
                    "<path d=\"M{x:.1} {:.1}v4\" stroke=\"black\"/><text x=\"{x:.1}\" y=\"{:.1}\" text-anchor=\"middle\">{}</text>\n",
                    y0 + ph,
                    y0 + ph + 16.0,
                    tick(ax.values[ix])
                ));
            }
            s.push_str(&format!(
                "<text x=\"{:.1}\" y=\"{:.1}\" text-anchor=\"middle\">{} (× scenario value)</text>\n",
                x0 + pw / 2.0,
                y0 + ph + 33.0,
                ax.factor.name()
            ));
            if let Some(ay) = ay {
                for iy in ticks(ny) {
                    let y = y0 + (ny as f64 - iy as f64 - 0.5) * ch;
                    s.push_str(&format!(
                        "<path d=\"M{x0:.1} {y:.1}h-4\" stroke=\"black\"/><text x=\"{:.1}\" y=\"{:.1}\" text-anchor=\"end\">{}</text>\n",
                        x0 - 6.0,
                        y + 4.0,
                        tick(ay.values[iy])
                    ));
                }
                let (lx, ly) = (x0 - 50.0, y0 + ph / 2.0);
                s.push_str(&format!(
                    "<text x=\"{lx:.1}\" y=\"{ly:.1}\" text-anchor=\"middle\" transform=\"rotate(-90 {lx:.1} {ly:.1})\">{} (× scenario value)</text>\n",
                    ay.factor.name()
                ));
            }
        }
    }
    // One colour bar for every panel, beside the first row.
    s.push_str("<g class=\"colourbar\">\n");
    for k in 0..50 {
        let t = 1.0 - k as f64 / 49.0;
        s.push_str(&format!(
            "<rect x=\"{bar_x:.1}\" y=\"{:.1}\" width=\"14\" height=\"{:.2}\" fill=\"{}\"/>\n",
            top + k as f64 * bh / 50.0,
            bh / 50.0 + 0.3,
            colour(t)
        ));
    }
    s.push_str(&format!(
        "<rect x=\"{bar_x:.1}\" y=\"{top:.1}\" width=\"14\" height=\"{bh:.1}\" fill=\"none\" stroke=\"black\"/>\n"
    ));
    if lo.is_finite() {
        let n = if hi > lo { 4 } else { 0 };
        for k in 0..=n {
            let f = if n == 0 { 0.0 } else { k as f64 / n as f64 };
            let y = top + bh * (1.0 - f);
            s.push_str(&format!(
                "<path d=\"M{:.1} {y:.1}h4\" stroke=\"black\"/><text x=\"{:.1}\" y=\"{:.1}\" font-size=\"11\">{:.2e}</text>\n",
                bar_x + 14.0,
                bar_x + 20.0,
                y + 4.0,
                10f64.powf(lo + f * decades)
            ));
        }
    }
    let (lx, ly) = (bar_x + 96.0, top + bh / 2.0);
    s.push_str(&format!(
        "<text x=\"{lx:.1}\" y=\"{ly:.1}\" text-anchor=\"middle\" transform=\"rotate(-90 {lx:.1} {ly:.1})\">{} ({unit})</text>\n</g>\n",
        xml(metric)
    ));
    s.push_str("</svg>\n");
    Ok(s)
}

/// First, middle and last index of `n` (each once).
fn ticks(n: usize) -> Vec<usize> {
    let mut t = vec![0, n / 2, n - 1];
    t.dedup();
    t
}

/// A colour on a perceptually ordered dark-blue -> yellow ramp, `t` in 0..=1.
fn colour(t: f64) -> String {
    const STOPS: [(f64, f64, f64); 5] = [
        (68.0, 1.0, 84.0),
        (59.0, 82.0, 139.0),
        (33.0, 145.0, 140.0),
        (94.0, 201.0, 98.0),
        (253.0, 231.0, 37.0),
    ];
    let t = t.clamp(0.0, 1.0) * (STOPS.len() - 1) as f64;
    let i = (t as usize).min(STOPS.len() - 2);
    let f = t - i as f64;
    let (a, b) = (STOPS[i], STOPS[i + 1]);
    let m = |x: f64, y: f64| (x + (y - x) * f).round() as u8;
    format!("#{:02x}{:02x}{:02x}", m(a.0, b.0), m(a.1, b.1), m(a.2, b.2))
}

fn xml(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}
