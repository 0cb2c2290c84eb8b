//! The paper-style comparison figure (SVG via plotters).

use anyhow::{anyhow, Result};
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;
use sea_core::Experiment;
use sea_core::Row;

/// The range of the finite values, padded by 5 % (one unit either side if there is no spread).
pub fn padded_range(values: impl IntoIterator<Item = f64>) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in values.into_iter().filter(|v| v.is_finite()) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if lo.partial_cmp(&hi) != Some(std::cmp::Ordering::Less) {
        lo -= 1.0;
        hi += 1.0;
    }
    let pad = 0.05 * (hi - lo);
    (lo - pad, hi + pad)
}

/// Draws `points` as a line of `color` and `width` with a legend entry `label`.
pub fn labelled_line<'a, DB, X, Y>(
    chart: &mut ChartContext<'a, DB, Cartesian2d<X, Y>>,
    points: impl IntoIterator<Item = (X::ValueType, Y::ValueType)>,
    color: RGBColor,
    width: u32,
    label: impl Into<String>,
) -> Result<()>
where
    DB: DrawingBackend + 'a,
    X: Ranged,
    Y: Ranged,
    X::ValueType: Clone + 'static,
    Y::ValueType: Clone + 'static,
    DB::ErrorType: 'static,
{
    chart
        .draw_series(LineSeries::new(points, color.stroke_width(width)))
        .map_err(|err| anyhow!("{err}"))?
        .label(label)
        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], color));
    Ok(())
}

/// Draws `bars` (`(from, to, height)`) as translucent filled bars of `color` with an outline,
/// and a legend entry `label` (a filled swatch): overlaid bar series stay readable.
pub fn labelled_bars<'a, DB, X>(
    chart: &mut ChartContext<'a, DB, Cartesian2d<X, RangedCoordf64>>,
    bars: impl IntoIterator<Item = (f64, f64, f64)>,
    color: RGBColor,
    label: impl Into<String>,
) -> Result<()>
where
    DB: DrawingBackend + 'a,
    X: Ranged<ValueType = f64>,
    DB::ErrorType: 'static,
{
    let bars: Vec<(f64, f64, f64)> = bars.into_iter().filter(|b| b.2 > 0.0).collect();
    chart
        .draw_series(
            bars.iter()
                .map(|&(a, b, h)| Rectangle::new([(a, 0.0), (b, h)], color.mix(0.35).filled())),
        )
        .map_err(|err| anyhow!("{err}"))?
        .label(label)
        .legend(move |(x, y)| {
            Rectangle::new([(x, y - 5), (x + 20, y + 5)], color.mix(0.5).filled())
        });
    chart
        .draw_series(
            bars.iter()
                .map(|&(a, b, h)| Rectangle::new([(a, 0.0), (b, h)], color.stroke_width(1))),
        )
        .map_err(|err| anyhow!("{err}"))?;
    Ok(())
}

/// Draws a dashed vertical line of `color` and `width` at each of `xs`, from `y0` to `y1`.
pub fn percentile_marks<'a, DB, X>(
    chart: &mut ChartContext<'a, DB, Cartesian2d<X, RangedCoordf64>>,
    xs: &[f64],
    (y0, y1): (f64, f64),
    color: RGBColor,
    width: u32,
) -> Result<()>
where
    DB: DrawingBackend + 'a,
    X: Ranged<ValueType = f64>,
    DB::ErrorType: 'static,
{
    for &x in xs {
        chart
            .draw_series(DashedLineSeries::new(
                [(x, y0), (x, y1)],
                6,
                4,
                color.stroke_width(width),
            ))
            .map_err(|err| anyhow!("{err}"))?;
    }
    Ok(())
}

/// Draws the legend box of a chart's labelled series (white, framed), at the middle right.
pub fn legend<'a, DB, X, Y>(chart: &mut ChartContext<'a, DB, Cartesian2d<X, Y>>) -> Result<()>
where
    DB: DrawingBackend + 'a,
    X: Ranged,
    Y: Ranged,
    DB::ErrorType: 'static,
{
    legend_at(chart, SeriesLabelPosition::MiddleRight)
}

/// [`legend`] at `position`.
pub fn legend_at<'a, DB, X, Y>(
    chart: &mut ChartContext<'a, DB, Cartesian2d<X, Y>>,
    position: SeriesLabelPosition,
) -> Result<()>
where
    DB: DrawingBackend + 'a,
    X: Ranged,
    Y: Ranged,
    DB::ErrorType: 'static,
{
    chart
        .configure_series_labels()
        .position(position)
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .label_font(("sans-serif", 14))
        .draw()
        .map_err(|err| anyhow!("{err}"))?;
    Ok(())
}

/// Draws reference, PRC and DFC (position or spring force), the torques, and the mismatched
/// disturbance estimate against the truth, one panel each.
pub fn compare_svg(path: &str, e: &Experiment, prc: &[Row], dfc: &[Row]) -> Result<()> {
    if !path.ends_with(".svg") {
        return Err(anyhow!(
            "--plot: only .svg output is supported, got {path:?}"
        ));
    }
    let force = matches!(e.controller.mode, sea_core::Mode::Force);
    let root = SVGBackend::new(path, (1000, 900)).into_drawing_area();
    root.fill(&WHITE).map_err(|err| anyhow!("{err}"))?;
    let panels = root.split_evenly((3, 1));
    let t_end = e.duration_s;
    let main: fn(&Row) -> f64 = if force {
        |s| s.spring_force_true * 1e3
    } else {
        |s| s.q2_true
    };
    let main_label = if force {
        "spring force (mN m)"
    } else {
        "q2 (rad)"
    };
    let r_of: fn(&Row) -> f64 = if force { |s| s.r * 1e3 } else { |s| s.r };
    type Series<'a> = (&'a str, &'a [Row], fn(&Row) -> f64, RGBColor);
    let draw = |area: &DrawingArea<SVGBackend, plotters::coord::Shift>,
                title: &str,
                series: &[Series]|
     -> Result<()> {
        let (lo, hi) = padded_range(series.iter().flat_map(|(_, rows, f, _)| rows.iter().map(f)));
        let mut chart = ChartBuilder::on(area)
            .caption(title, ("sans-serif", 18))
            .margin(8)
            .x_label_area_size(28)
            .y_label_area_size(70)
            .build_cartesian_2d(0.0..t_end, lo..hi)
            .map_err(|err| anyhow!("{err}"))?;
        chart
            .configure_mesh()
            .x_desc("t (s)")
            .draw()
            .map_err(|err| anyhow!("{err}"))?;
        for (name, rows, f, color) in series {
            let step = (rows.len() / 4000).max(1);
            let points = rows.iter().step_by(step).map(|s| (s.t, f(s)));
            labelled_line(&mut chart, points, *color, 1, *name)?;
        }
        legend(&mut chart)
    };
    let blue = RGBColor(31, 119, 180);
    let red = RGBColor(214, 39, 40);
    let grey = RGBColor(90, 90, 90);
    draw(
        &panels[0],
        &format!("{}: {main_label}", e.name),
        &[
            ("reference", prc, r_of, grey),
            ("PRC", prc, main, blue),
            ("DFC", dfc, main, red),
        ],
    )?;
    draw(
        &panels[1],
        "motor torque u (N m)",
        &[("PRC", prc, |s| s.u, blue), ("DFC", dfc, |s| s.u, red)],
    )?;
    draw(
        &panels[2],
        "mismatched disturbance (N m): estimate vs truth (PRC run)",
        &[
            ("estimate", prc, |s| s.tau_mis_hat, blue),
            ("true", prc, |s| s.tau_mis_true, RGBColor(0, 0, 0)),
        ],
    )?;
    root.present()
        .map_err(|err| anyhow!("cannot write {path}: {err}"))?;
    Ok(())
}
