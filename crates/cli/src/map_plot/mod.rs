//! The figures of `sea map --plot` and `sea map plot`: heat maps of a grid (one, two or three
//! axes; a third axis as small multiples, one row of law panels per value) and, for Monte Carlo,
//! a histogram and an ECDF of the metric per law with the summary's percentiles marked.
//!
//! Every figure is a pure function of the map's spec and cells (no clock, no thread count, no
//! font metrics beyond plotters' built-in estimate), so the same map gives the same bytes.
//! Cells are looked up by their index: a shard or an interrupted map draws its missing cells
//! grey (grids) or counts only the runs present (Monte Carlo), and says so in the title.

mod heatmap;
mod monte_carlo;

pub use heatmap::heatmap_svg;
pub use monte_carlo::{monte_carlo_svg, MAX_METRICS};

use anyhow::{anyhow, bail, Result};
use sea_core::map::GridSpec;

/// Most slices (values of the third axis) drawn as rows in one figure; more needs `--slice`.
pub const MAX_SLICES: usize = 12;

/// The unit of `metric` in a run of the given mode: the tracking error's (rad in position
/// mode, N m of spring torque in force mode) or the torques' (N m).
pub fn metric_unit(force: bool, metric: &str) -> &'static str {
    let torque = ["control_effort", "u_noise", "estimate_error"];
    if torque.iter().any(|t| metric.starts_with(t)) || force {
        "N m"
    } else {
        "rad"
    }
}

/// The rows of a grid figure: which axis runs left to right, which bottom to top, and which
/// axis (and which of its values, one row each) the slices are.
#[derive(Debug, Clone, PartialEq)]
pub struct Layout {
    /// The axis along x.
    pub x: usize,
    /// The axis along y (none for a one-axis map).
    pub y: Option<usize>,
    /// The sliced axis and the value indices drawn, one row each (none: one row).
    pub slices: Option<(usize, Vec<usize>)>,
}

/// The layout of `g`: axes 1 and 2 as x and y, a third axis as one row per value; with
/// `slice` (`F=VALUE` or `F=#I`, 0-based index) only that value of axis F, the other axes as x
/// and y. A value must be on the axis (within 1e-9 relative).
pub fn layout(g: &GridSpec, slice: Option<&str>) -> Result<Layout> {
    let n = g.axes.len();
    let Some(s) = slice else {
        return match n {
            1 => Ok(Layout {
                x: 0,
                y: None,
                slices: None,
            }),
            2 => Ok(Layout {
                x: 0,
                y: Some(1),
                slices: None,
            }),
            3 => {
                let k = g.axes[2].values.len();
                if k > MAX_SLICES {
                    bail!(
                        "--plot draws at most {MAX_SLICES} slices of the third axis ({} has {k} values); pick one with --slice {}=VALUE",
                        g.axes[2].factor.name(),
                        g.axes[2].factor.name()
                    );
                }
                Ok(Layout {
                    x: 0,
                    y: Some(1),
                    slices: Some((2, (0..k).collect())),
                })
            }
            _ => bail!("--plot draws maps of 1 to 3 axes, this one has {n}"),
        };
    };
    if n < 2 {
        bail!("--slice: this map has one axis, nothing to slice");
    }
    let (f, v) = s
        .split_once('=')
        .ok_or_else(|| anyhow!("--slice: expected FACTOR=VALUE or FACTOR=#INDEX, got {s:?}"))?;
    let axis = g
        .axes
        .iter()
        .position(|a| a.factor.name() == f.trim())
        .ok_or_else(|| {
            let names: Vec<&str> = g.axes.iter().map(|a| a.factor.name()).collect();
            anyhow!(
                "--slice: {f:?} is not an axis of this map ({})",
                names.join(", ")
            )
        })?;
    let values = &g.axes[axis].values;
    let shown = || {
        values
            .iter()
            .map(|v| tick(*v))
            .collect::<Vec<_>>()
            .join(", ")
    };
    let at = if let Some(i) = v.trim().strip_prefix('#') {
        let i: usize = i
            .parse()
            .map_err(|_| anyhow!("--slice {f}: bad index {v:?}"))?;
        if i >= values.len() {
            bail!(
                "--slice {f}: index {i} is not on the axis (0..{})",
                values.len()
            );
        }
        i
    } else {
        let x: f64 = v
            .trim()
            .parse()
            .map_err(|_| anyhow!("--slice {f}: not a number: {v:?}"))?;
        values
            .iter()
            .position(|a| (a - x).abs() <= 1e-9 * a.abs().max(x.abs()))
            .ok_or_else(|| {
                anyhow!(
                    "--slice {f}={v}: not a value of the axis; it has {}",
                    shown()
                )
            })?
    };
    let rest: Vec<usize> = (0..n).filter(|&k| k != axis).collect();
    Ok(Layout {
        x: rest[0],
        y: rest.get(1).copied(),
        slices: Some((axis, vec![at])),
    })
}

/// The cell index of law `law_index` at the per-axis value indices `at` (the last axis fastest,
/// as `GridSpec::coords`).
fn cell_index(g: &GridSpec, law_index: usize, at: &[usize]) -> usize {
    let point = g
        .axes
        .iter()
        .zip(at)
        .fold(0, |p, (a, &i)| p * a.values.len() + i);
    law_index * g.points() + point
}

/// An axis value as a label (three decimals at most).
fn tick(v: f64) -> String {
    format!("{}", (v * 1000.0).round() / 1000.0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use sea_core::map::{Axis, Factor};
    use sea_core::Law;

    fn g3() -> GridSpec {
        GridSpec {
            axes: vec![
                Axis::linspace(Factor::M2, 0.5, 2.0, 3).unwrap(),
                Axis::linspace(Factor::K, 0.6, 1.4, 2).unwrap(),
                Axis::linspace(Factor::Load, 0.5, 1.5, 3).unwrap(),
            ],
            laws: vec![Law::Prc, Law::Dfc],
        }
    }

    #[test]
    fn cell_index_is_the_inverse_of_coords() {
        let g = g3();
        for i in 0..g.cell_count() {
            let (law, at) = g.coords(i).unwrap();
            let li = g.laws.iter().position(|l| *l == law).unwrap();
            assert_eq!(cell_index(&g, li, &at), i);
        }
    }

    #[test]
    fn slices_pick_a_value_on_the_axis_or_refuse() {
        let g = g3();
        let all = layout(&g, None).unwrap();
        assert_eq!(all.slices, Some((2, vec![0, 1, 2])));
        let one = layout(&g, Some("load=1.5")).unwrap();
        assert_eq!((one.x, one.y, one.slices), (0, Some(1), Some((2, vec![2]))));
        let by_index = layout(&g, Some("m2=#1")).unwrap();
        assert_eq!(
            (by_index.x, by_index.y, by_index.slices),
            (1, Some(2), Some((0, vec![1])))
        );
        for (bad, why) in [
            ("load=1.2", "not a value of the axis"),
            ("load=#3", "not on the axis"),
            ("friction=1", "not an axis"),
            ("load", "FACTOR=VALUE"),
            ("load=x", "not a number"),
        ] {
            let err = layout(&g, Some(bad)).unwrap_err().to_string();
            assert!(err.contains(why), "{bad}: {err}");
        }
        let mut many = g3();
        many.axes[2] = Axis::linspace(Factor::Load, 0.5, 1.5, MAX_SLICES + 1).unwrap();
        assert!(layout(&many, None)
            .unwrap_err()
            .to_string()
            .contains("--slice"));
    }
}
