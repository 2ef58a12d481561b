//! The report's figures, drawn by plotters into SVG strings.

use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::prelude::*;

use crate::data::{truth_at, wrap_deg, HeadingPoint, LogData, Thinned};

/// One figure: a short name (its element id and file name), a title and the SVG.
#[derive(Clone, Debug)]
pub struct Figure {
    /// Short name: `heading`, `correction`, `innovations`, `nis`, `gnss`, `track`, `truth`.
    pub name: &'static str,
    /// Caption.
    pub caption: String,
    /// The SVG document.
    pub svg: String,
}

const WIDTH: u32 = 960;
const HEIGHT: u32 = 320;
/// Room right of each plot for its legend, px.
const LEGEND_W: u32 = 190;
const RAW: RGBColor = RGBColor(90, 90, 90);
const FORWARD: RGBColor = RGBColor(31, 119, 180);
const SMOOTHED: RGBColor = RGBColor(214, 39, 40);
const BOUND: RGBColor = RGBColor(44, 160, 44);
const COMPONENTS: [RGBColor; 6] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
];
/// A 99 % two-sided normal tail as sigmas: the χ² bound drawn on the NIS plot.
const SIGMA_99: f64 = 2.575_829_303_548_901;

type Result<T> = std::result::Result<T, String>;
type Chart<'a, 'b> = ChartContext<'a, SVGBackend<'b>, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

fn err<E: std::fmt::Debug>(e: E) -> String {
    format!("{e:?}")
}

/// "1 epoch", "2 epochs".
pub fn count(n: u64, what: &str) -> String {
    format!("{n} {what}{}", if n == 1 { "" } else { "s" })
}

/// Draws every figure the data allows.
pub fn figures(d: &LogData) -> Result<Vec<Figure>> {
    let mut out = vec![
        heading(d)?,
        correction(d)?,
        innovations(d)?,
        nis(d)?,
        gnss(d)?,
        track(d)?,
    ];
    if !d.truth.is_empty() && !d.truth_dropped {
        out.push(truth(d)?);
    }
    Ok(out)
}

/// The range of finite values, padded by 5 % (and by 1 when flat or empty).
fn range(values: impl IntoIterator<Item = f64>) -> std::ops::Range<f64> {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in values.into_iter().filter(|v| v.is_finite()) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if lo > hi {
        return 0.0..1.0;
    }
    let pad = if hi - lo > 0.0 { 0.05 * (hi - lo) } else { 1.0 };
    (lo - pad)..(hi + pad)
}

fn time_range(d: &LogData) -> std::ops::Range<f64> {
    let ts = d
        .forward
        .items
        .iter()
        .chain(&d.smoothed.items)
        .map(|p| d.t_s(p.time_ns));
    let r = range(ts);
    r.start.max(0.0)..r.end
}

/// Draws on a new SVG of `size` and returns it.
fn svg(
    size: (u32, u32),
    draw: impl FnOnce(&DrawingArea<SVGBackend<'_>, Shift>) -> Result<()>,
) -> Result<String> {
    let mut s = String::new();
    {
        let root = SVGBackend::with_string(&mut s, size).into_drawing_area();
        root.fill(&WHITE).map_err(err)?;
        draw(&root)?;
        root.present().map_err(err)?;
    }
    Ok(s)
}

/// Every figure's layout: its margins, label areas and the room on the right for the legend.
fn frame<'a, 'b>(
    root: &'a DrawingArea<SVGBackend<'b>, Shift>,
) -> ChartBuilder<'a, 'a, SVGBackend<'b>> {
    let mut builder = ChartBuilder::on(root);
    builder
        .margin(10)
        .margin_right(LEGEND_W)
        .x_label_area_size(40)
        .y_label_area_size(65);
    builder
}

/// A chart of `x` against `y`, its mesh drawn, with room on the right for the legend.
fn chart<'a, 'b>(
    root: &'a DrawingArea<SVGBackend<'b>, Shift>,
    x: std::ops::Range<f64>,
    y: std::ops::Range<f64>,
    x_desc: &str,
    y_desc: &str,
) -> Result<Chart<'a, 'b>> {
    let mut chart = frame(root).build_cartesian_2d(x, y).map_err(err)?;
    chart
        .configure_mesh()
        .x_desc(x_desc)
        .y_desc(y_desc)
        .draw()
        .map_err(err)?;
    Ok(chart)
}

const TIME: &str = "time since the first epoch, s";

/// How a legend entry is drawn.
#[derive(Clone, Copy)]
enum Glyph {
    Line(RGBColor),
    Dashed(RGBColor),
    Dot(RGBColor),
    Cross(RGBColor),
}

type Keys = Vec<(String, Glyph)>;

/// Draws the legend in the room right of the plot (on the whole figure, where it hides no
/// data and nothing clips it).
fn legend(root: &DrawingArea<SVGBackend<'_>, Shift>, keys: &Keys) -> Result<()> {
    let x = (root.dim_in_pixel().0 - LEGEND_W + 12) as i32;
    for (k, (label, glyph)) in keys.iter().enumerate() {
        let y = 18 + 18 * k as i32;
        let line = |a: i32, b: i32, c: RGBColor| {
            root.draw(&PathElement::new(
                vec![(x + a, y), (x + b, y)],
                c.stroke_width(2),
            ))
        };
        match *glyph {
            Glyph::Line(c) => line(0, 22, c),
            Glyph::Dashed(c) => line(0, 8, c).and_then(|()| line(14, 22, c)),
            Glyph::Dot(c) => root.draw(&Circle::new((x + 11, y), 3, c.filled())),
            Glyph::Cross(c) => root.draw(&Cross::new((x + 11, y), 4, c.stroke_width(2))),
        }
        .map_err(err)?;
        let font = ("sans-serif", 13).into_font();
        root.draw(&Text::new(label.clone(), (x + 30, y - 7), font))
            .map_err(err)?;
    }
    Ok(())
}

/// Splits a heading track where it wraps through north, so no line crosses the plot.
fn unwrapped_segments(points: impl Iterator<Item = (f64, f64)>) -> Vec<Vec<(f64, f64)>> {
    let mut segments: Vec<Vec<(f64, f64)>> = vec![Vec::new()];
    let mut last: Option<f64> = None;
    for (t, v) in points {
        if last.is_some_and(|l| (v - l).abs() > 180.0) {
            segments.push(Vec::new());
        }
        segments.last_mut().expect("one segment").push((t, v));
        last = Some(v);
    }
    segments
}

fn smoothed(d: &LogData) -> bool {
    !d.smoothed.items.is_empty()
}

/// The software DG feeds every correction back into its mechanisation (model `ins`).
fn closed_loop(d: &LogData) -> bool {
    d.metadata.get("model").is_some_and(|m| m == "ins")
}

fn heading(d: &LogData) -> Result<Figure> {
    let svg = svg((WIDTH, HEIGHT), |root| {
        let mut chart = chart(root, time_range(d), 0.0..360.0, TIME, "heading, deg")?;
        let mut keys = Keys::new();
        let tracks: [(&str, &Thinned<HeadingPoint>, bool, RGBColor); 3] = [
            ("forward", &d.forward, false, FORWARD),
            ("smoothed", &d.smoothed, false, SMOOTHED),
            ("raw (dashed)", &d.forward, true, RAW),
        ];
        for (label, s, raw, colour) in tracks {
            let points = s.items.iter().map(|p| {
                let v = if raw { p.raw_deg } else { p.heading_deg };
                (d.t_s(p.time_ns), v.rem_euclid(360.0))
            });
            for (k, seg) in unwrapped_segments(points).into_iter().enumerate() {
                if seg.is_empty() {
                    continue;
                }
                if raw {
                    chart.draw_series(DashedLineSeries::new(seg, 5, 5, colour.stroke_width(1)))
                } else {
                    chart.draw_series(LineSeries::new(seg, colour.stroke_width(2)))
                }
                .map_err(err)?;
                if k == 0 {
                    let glyph = if raw {
                        Glyph::Dashed(colour)
                    } else {
                        Glyph::Line(colour)
                    };
                    keys.push((label.to_string(), glyph));
                }
            }
        }
        legend(root, &keys)
    })?;
    Ok(Figure {
        name: "heading",
        caption: format!(
            "Heading: the forward (real-time) estimate{}, and the raw reading dashed{}",
            if smoothed(d) {
                ", the smoothed one"
            } else {
                ""
            },
            if closed_loop(d) {
                " (the software DG's mechanisation, corrected at every epoch, so it lies on the forward track)"
            } else {
                " (the DG's own; it differs from the estimate by the correction below)"
            }
        ),
        svg,
    })
}

/// A point with a band: time s, value, half-width.
type Banded = (f64, f64, f64);

/// Draws `(t, value, half-width)` with a band of that half-width around it.
fn band_series(
    chart: &mut Chart<'_, '_>,
    keys: &mut Keys,
    points: &[(f64, f64, f64)],
    colour: RGBColor,
    label: &str,
) -> Result<()> {
    let mut outline: Vec<(f64, f64)> = points.iter().map(|(t, v, s)| (*t, v + s)).collect();
    outline.extend(points.iter().rev().map(|(t, v, s)| (*t, v - s)));
    chart
        .draw_series(std::iter::once(Polygon::new(
            outline,
            colour.mix(0.2).filled(),
        )))
        .map_err(err)?;
    chart
        .draw_series(LineSeries::new(
            points.iter().map(|(t, v, _)| (*t, *v)),
            colour.stroke_width(1),
        ))
        .map_err(err)?;
    keys.push((label.to_string(), Glyph::Line(colour)));
    Ok(())
}

fn correction(d: &LogData) -> Result<Figure> {
    let series: Vec<(&str, Vec<Banded>, RGBColor)> = [
        ("forward ± σ", &d.forward, FORWARD),
        ("smoothed ± σ", &d.smoothed, SMOOTHED),
    ]
    .into_iter()
    .filter(|(_, s, _)| !s.items.is_empty())
    .map(|(label, s, colour)| {
        let points = s
            .items
            .iter()
            .map(|p| {
                let c = wrap_deg(p.heading_deg - p.raw_deg) * 60.0;
                (d.t_s(p.time_ns), c, p.sigma_deg * 60.0)
            })
            .collect();
        (label, points, colour)
    })
    .collect();
    let y = range(
        series
            .iter()
            .flat_map(|(_, p, _)| p.iter().flat_map(|(_, c, s)| [c - s, c + s])),
    );
    let svg = svg((WIDTH, HEIGHT), |root| {
        let mut chart = chart(root, time_range(d), y, TIME, "corrected − raw, arcmin")?;
        let mut keys = Keys::new();
        for (label, points, colour) in &series {
            band_series(&mut chart, &mut keys, points, *colour, label)?;
        }
        legend(root, &keys)
    })?;
    Ok(Figure {
        name: "correction",
        caption: format!(
            "Heading correction (corrected − raw heading = −γ) with its one-sigma band{}",
            if closed_loop(d) {
                ": the software DG feeds each correction back into its mechanisation, so the forward one is only the epoch's own step; the smoothed one is what the whole log adds"
            } else {
                ""
            }
        ),
        svg,
    })
}

/// The innovation components' names, by the output's model.
fn component_names(d: &LogData) -> Vec<String> {
    let names: &[&str] = match d.metadata.get("model").map(String::as_str) {
        Some("dg9") | Some("dg9-consistent") => {
            &["y1 accelerometer (m/s²)", "y2 north velocity (m/s)"]
        }
        Some("dg15") | Some("dg15-consistent") => &[
            "y1 north accelerometer (m/s²)",
            "y2 north velocity (m/s)",
            "y3 east accelerometer (m/s²)",
            "y4 east velocity (m/s)",
        ],
        Some("ins") => &[
            "north velocity (m/s)",
            "east velocity (m/s)",
            "zero rate (rad/s)",
            "north position (m)",
            "east position (m)",
            "course (rad)",
        ],
        _ => &[],
    };
    (0..d.components)
        .map(|k| {
            names
                .get(k)
                .map_or_else(|| format!("component {k}"), |n| n.to_string())
        })
        .collect()
}

fn innovations(d: &LogData) -> Result<Figure> {
    let names = component_names(d);
    // Per component, its measured values (a masked component is written as 0).
    let per: Vec<Vec<(f64, f64)>> = (0..d.components)
        .map(|k| {
            d.updates
                .items
                .iter()
                .filter_map(|u| {
                    let v = *u.innovation.get(k)?;
                    (v != 0.0).then(|| (d.t_s(u.time_ns), v))
                })
                .collect()
        })
        .collect();
    let y = range(per.iter().flatten().map(|p| p.1));
    let svg = svg((WIDTH, HEIGHT), |root| {
        let mut chart = chart(
            root,
            time_range(d),
            y,
            TIME,
            "y − H x⁻ (units by component)",
        )?;
        let mut keys = Keys::new();
        for (k, points) in per.iter().enumerate().filter(|(_, p)| !p.is_empty()) {
            let colour = COMPONENTS[k % COMPONENTS.len()];
            chart
                .draw_series(points.iter().map(|p| Circle::new(*p, 1, colour.filled())))
                .map_err(err)?;
            keys.push((names[k].clone(), Glyph::Dot(colour)));
        }
        legend(root, &keys)
    })?;
    let unmeasured: Vec<&str> = per
        .iter()
        .zip(&names)
        .filter(|(p, _)| p.is_empty())
        .map(|(_, n)| n.as_str())
        .collect();
    Ok(Figure {
        name: "innovations",
        caption: format!(
            "Innovations y − H x⁻ of the {}, each component where it was measured{}",
            count(d.updates.seen(), "update"),
            if unmeasured.is_empty() {
                String::new()
            } else {
                format!(" (never measured: {})", unmeasured.join(", "))
            }
        ),
        svg,
    })
}

fn nis(d: &LogData) -> Result<Figure> {
    let floor = 1e-3;
    let bound = |dim: usize| dgkf_filter::gate::nis_threshold(SIGMA_99, dim.max(1));
    let mut updates: Vec<(f64, f64, usize)> = d
        .updates
        .items
        .iter()
        .filter(|u| !u.rejected)
        .map(|u| (d.t_s(u.time_ns), u.nis, u.dim))
        .collect();
    updates.sort_by(|a, b| a.0.total_cmp(&b.0));
    let top = updates
        .iter()
        .map(|u| u.1)
        .chain(d.rejected.iter().map(|(_, n)| *n))
        .chain(d.gate_nis)
        .chain(updates.iter().filter_map(|u| bound(u.2)))
        .filter(|v| v.is_finite())
        .fold(1.0f64, f64::max)
        * 2.0;
    let tr = time_range(d);
    let svg = svg((WIDTH, HEIGHT), |root| {
        let mut chart = frame(root)
            .build_cartesian_2d(tr.clone(), (floor..top).log_scale())
            .map_err(err)?;
        chart
            .configure_mesh()
            .x_desc(TIME)
            .y_desc("NIS")
            .draw()
            .map_err(err)?;
        chart
            .draw_series(
                updates
                    .iter()
                    .map(|(t, n, _)| Circle::new((*t, n.max(floor)), 1, FORWARD.filled())),
            )
            .map_err(err)?;
        let mut keys: Keys = vec![("NIS".into(), Glyph::Dot(FORWARD))];
        // Per update: its dimension (the NIS's mean if consistent) and the χ² 99 % bound.
        let steps = |f: &dyn Fn(usize) -> f64| -> Vec<(f64, f64)> {
            updates.iter().map(|(t, _, dim)| (*t, f(*dim))).collect()
        };
        chart
            .draw_series(LineSeries::new(
                steps(&|dim| dim as f64),
                BLACK.stroke_width(1),
            ))
            .map_err(err)?;
        keys.push(("dimension (its mean)".into(), Glyph::Line(BLACK)));
        chart
            .draw_series(LineSeries::new(
                steps(&|dim| bound(dim).unwrap_or(floor)),
                BOUND.stroke_width(1),
            ))
            .map_err(err)?;
        keys.push(("χ² 99 % of it".into(), Glyph::Line(BOUND)));
        if let Some(g) = d.gate_nis.filter(|g| g.is_finite()) {
            chart
                .draw_series(LineSeries::new(
                    vec![(tr.start, g), (tr.end, g)],
                    SMOOTHED.stroke_width(2),
                ))
                .map_err(err)?;
            keys.push((format!("gate: {g:.2}"), Glyph::Line(SMOOTHED)));
        }
        if !d.rejected.is_empty() {
            chart
                .draw_series(d.rejected.iter().map(|(t, n)| {
                    Cross::new((d.t_s(*t), n.max(floor)), 4, SMOOTHED.stroke_width(2))
                }))
                .map_err(err)?;
            keys.push(("rejected".into(), Glyph::Cross(SMOOTHED)));
        }
        legend(root, &keys)
    })?;
    let (sum, dims) = d.accepted_nis_dim;
    let accepted = d.accepted_count.max(1) as f64;
    Ok(Figure {
        name: "nis",
        caption: format!(
            "Normalised innovation squared of the accepted updates: mean {:.2} over a mean dimension {:.2} (ratio {:.2}; 1 when the stated sigmas are honest), with the χ² 99 % bound of each update's dimension{}",
            sum / accepted,
            dims as f64 / accepted,
            if dims > 0 { sum / dims as f64 } else { f64::NAN },
            if d.gate_nis.is_some() {
                format!(
                    "; {} by the gate{}",
                    count(d.rejected_count, "update") + " rejected",
                    used_late(d)
                )
            } else {
                "; the gate is off".to_string()
            }
        ),
        svg,
    })
}

fn gnss(d: &LogData) -> Result<Figure> {
    let svg = svg((WIDTH, 190), |root| {
        let mut chart = frame(root)
            .build_cartesian_2d(time_range(d), -0.5f64..2.5f64)
            .map_err(err)?;
        chart
            .configure_mesh()
            .disable_y_mesh()
            .y_labels(3)
            .y_label_formatter(&|y| {
                match y.round() as i64 {
                    0 => "measured",
                    1 => "rejected",
                    2 => "coasted",
                    _ => "",
                }
                .to_string()
            })
            .x_desc(TIME)
            .draw()
            .map_err(err)?;
        let tick = |t: f64, row: f64| vec![(t, row - 0.3), (t, row + 0.3)];
        let rows: [(Vec<f64>, f64, RGBColor); 3] = [
            (
                d.updates
                    .items
                    .iter()
                    .filter(|u| !u.rejected)
                    .map(|u| d.t_s(u.time_ns))
                    .collect(),
                0.0,
                FORWARD,
            ),
            (
                d.rejected.iter().map(|(t, _)| d.t_s(*t)).collect(),
                1.0,
                SMOOTHED,
            ),
            (d.coasted_ns.iter().map(|t| d.t_s(*t)).collect(), 2.0, RAW),
        ];
        for (times, row, colour) in rows {
            chart
                .draw_series(
                    times
                        .into_iter()
                        .map(|t| PathElement::new(tick(t, row), colour.stroke_width(1))),
                )
                .map_err(err)?;
        }
        Ok(())
    })?;
    Ok(Figure {
        name: "gnss",
        caption: format!(
            "GNSS accounting per epoch: {} measured{}, {} rejected by the gate, {} coasted (no usable GNSS record: gaps and configured outages)",
            d.accepted_count,
            used_late(d),
            d.rejected_count,
            d.coasted_count
        ),
        svg,
    })
}

fn track(d: &LogData) -> Result<Figure> {
    let (w, h) = (WIDTH, 480u32);
    let pts = &d.track.items;
    let xr = range(pts.iter().map(|p| p.1));
    let yr = range(pts.iter().map(|p| p.2));
    // Equal scales: widen the narrower span to the plot's aspect (label areas aside).
    let (pw, ph) = ((w - 85 - LEGEND_W) as f64, (h - 60) as f64);
    let per_px = ((xr.end - xr.start) / pw).max((yr.end - yr.start) / ph);
    let (cx, cy) = ((xr.start + xr.end) / 2.0, (yr.start + yr.end) / 2.0);
    let xr = (cx - per_px * pw / 2.0)..(cx + per_px * pw / 2.0);
    let yr = (cy - per_px * ph / 2.0)..(cy + per_px * ph / 2.0);
    // The track is broken where poses are missing (a GNSS gap): no chord across it.
    let mut gaps: Vec<i64> = pts.windows(2).map(|w| w[1].0 - w[0].0).collect();
    gaps.sort_unstable();
    let typical = gaps.get(gaps.len() / 2).copied().unwrap_or(0);
    let gap_ns = (3 * typical).max(1_500_000_000);
    let mut segments: Vec<Vec<(f64, f64)>> = vec![Vec::new()];
    for (i, p) in pts.iter().enumerate() {
        if i > 0 && p.0 - pts[i - 1].0 > gap_ns {
            segments.push(Vec::new());
        }
        segments.last_mut().expect("one segment").push((p.1, p.2));
    }
    let svg = svg((w, h), |root| {
        let mut chart = chart(root, xr, yr, "east of the first fix, m", "north, m")?;
        let mut keys: Keys = vec![("track".into(), Glyph::Line(FORWARD))];
        for seg in &segments {
            chart
                .draw_series(LineSeries::new(
                    seg.iter().copied(),
                    FORWARD.stroke_width(2),
                ))
                .map_err(err)?;
        }
        if let Some(p) = pts.first() {
            chart
                .draw_series(std::iter::once(Circle::new((p.1, p.2), 5, BOUND.filled())))
                .map_err(err)?;
            keys.push(("first fix".into(), Glyph::Dot(BOUND)));
        }
        legend(root, &keys)
    })?;
    Ok(Figure {
        name: "track",
        caption: format!(
            "The track (/dgkf/pose, the best estimate, equal scales), {} plotted{}",
            count(pts.len() as u64, "point"),
            if segments.len() > 1 {
                format!(", broken at {}", count(segments.len() as u64 - 1, "gap"))
            } else {
                String::new()
            }
        ),
        svg,
    })
}

/// (t s, dgkf − truth arcmin, 3σ arcmin) at the epochs of `s` with a truth.
fn truth_error(d: &LogData, s: &Thinned<HeadingPoint>, raw: bool) -> Vec<(f64, f64, f64)> {
    s.items
        .iter()
        .filter_map(|p| {
            let truth = truth_at(&d.truth, p.time_ns)?;
            let h = if raw { p.raw_deg } else { p.heading_deg };
            Some((
                d.t_s(p.time_ns),
                wrap_deg(h - truth) * 60.0,
                p.sigma_deg * 60.0 * 3.0,
            ))
        })
        .collect()
}

fn truth(d: &LogData) -> Result<Figure> {
    let fwd = truth_error(d, &d.forward, false);
    let smo = truth_error(d, &d.smoothed, false);
    let raw = truth_error(d, &d.forward, true);
    let y = range(
        fwd.iter()
            .chain(&smo)
            .flat_map(|(_, e, s)| [e - s, e + s])
            .chain(raw.iter().map(|p| p.1)),
    );
    let svg = svg((WIDTH, HEIGHT), |root| {
        let mut chart = chart(root, time_range(d), y, TIME, "heading − truth, arcmin")?;
        let mut keys = Keys::new();
        for (points, label, colour) in [
            (&fwd, "forward ± 3σ", FORWARD),
            (&smo, "smoothed ± 3σ", SMOOTHED),
        ] {
            if !points.is_empty() {
                band_series(&mut chart, &mut keys, points, colour, label)?;
            }
        }
        chart
            .draw_series(DashedLineSeries::new(
                raw.iter().map(|p| (p.0, p.1)),
                5,
                5,
                RAW.stroke_width(1),
            ))
            .map_err(err)?;
        keys.push(("raw (dashed)".into(), Glyph::Dashed(RAW)));
        legend(root, &keys)
    })?;
    let inside = fwd.iter().filter(|(_, e, s)| e.abs() <= *s).count();
    Ok(Figure {
        name: "truth",
        caption: format!(
            "Heading error against the simulator's truth, with the filter's own ±3σ: the forward error is inside it at {inside} of {} plotted epochs",
            fwd.len()
        ),
        svg,
    })
}

/// ", N used late" when the look-ahead gate used any rejected update late (IMU logs), else "".
fn used_late(d: &LogData) -> String {
    if d.reinstated_count > 0 {
        format!(", {} used late", d.reinstated_count)
    } else {
        String::new()
    }
}
