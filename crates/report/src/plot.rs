//! The report's figures, drawn by plotters into SVG strings.

use plotters::coord::Shift;
use plotters::prelude::*;

use crate::data::{truth_at, wrap_deg, HeadingSeries, LogData};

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
const RAW: RGBColor = RGBColor(150, 150, 150);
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

fn err<E: std::fmt::Debug>(e: E) -> String {
    format!("{e:?}")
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
    let ts = d.forward.t_s.iter().chain(&d.smoothed.t_s).copied();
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

/// Splits a heading track where it wraps through north, so no line crosses the plot.
fn unwrapped_segments(t: &[f64], v: &[f64]) -> Vec<Vec<(f64, f64)>> {
    let mut segments: Vec<Vec<(f64, f64)>> = vec![Vec::new()];
    let mut last: Option<f64> = None;
    for (&t, &v) in t.iter().zip(v) {
        if last.is_some_and(|l| (v - l).abs() > 180.0) {
            segments.push(Vec::new());
        }
        segments.last_mut().expect("one segment").push((t, v));
        last = Some(v);
    }
    segments
}

fn legend_line(c: RGBColor) -> impl Fn((i32, i32)) -> PathElement<(i32, i32)> {
    move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2))
}

type Chart<'a, 'b> = ChartContext<
    'a,
    SVGBackend<'b>,
    Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
>;

/// A chart of time (s since the first epoch) against `y`, its mesh drawn.
fn time_chart<'a, 'b>(
    root: &'a DrawingArea<SVGBackend<'b>, Shift>,
    x: std::ops::Range<f64>,
    y: std::ops::Range<f64>,
    y_desc: &str,
) -> Result<Chart<'a, 'b>> {
    let mut chart = ChartBuilder::on(root)
        .margin(10)
        .x_label_area_size(40)
        .y_label_area_size(65)
        .build_cartesian_2d(x, y)
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc("time since the first epoch, s")
        .y_desc(y_desc)
        .draw()
        .map_err(err)?;
    Ok(chart)
}

/// Draws the chart's legend.
fn legend<'a, DB: DrawingBackend + 'a, CT: CoordTranslate>(
    chart: &mut ChartContext<'a, DB, CT>,
) -> Result<()> {
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .position(SeriesLabelPosition::UpperRight)
        .draw()
        .map_err(err)
}

fn heading(d: &LogData) -> Result<Figure> {
    let svg = svg((WIDTH, HEIGHT), |root| {
        let mut chart = time_chart(root, time_range(d), 0.0..360.0, "heading, deg")?;
        let tracks: [(&str, &HeadingSeries, bool, RGBColor); 3] = [
            ("raw (DG / mechanisation)", &d.forward, true, RAW),
            ("forward", &d.forward, false, FORWARD),
            ("smoothed", &d.smoothed, false, SMOOTHED),
        ];
        for (label, s, raw, colour) in tracks {
            if s.t_s.is_empty() {
                continue;
            }
            let values = if raw { &s.raw_deg } else { &s.heading_deg };
            for (k, seg) in unwrapped_segments(&s.t_s, values).into_iter().enumerate() {
                let drawn = chart
                    .draw_series(LineSeries::new(seg, colour.stroke_width(1)))
                    .map_err(err)?;
                if k == 0 {
                    drawn.label(label).legend(legend_line(colour));
                }
            }
        }
        legend(&mut chart)?;
        Ok(())
    })?;
    Ok(Figure {
        name: "heading",
        caption: "Heading: the raw reading, the forward (real-time) and the smoothed estimate"
            .into(),
        svg,
    })
}

/// Draws `values` with a `± k·sigma` band around them.
fn band_series<DB: DrawingBackend>(
    chart: &mut ChartContext<
        '_,
        DB,
        Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
    >,
    t: &[f64],
    values: &[f64],
    sigma: &[f64],
    colour: RGBColor,
    label: &str,
) -> Result<()> {
    let upper = t
        .iter()
        .zip(values)
        .zip(sigma)
        .map(|((t, v), s)| (*t, v + s));
    let lower = t
        .iter()
        .zip(values)
        .zip(sigma)
        .map(|((t, v), s)| (*t, v - s));
    let mut outline: Vec<(f64, f64)> = upper.collect();
    outline.extend(lower.rev());
    chart
        .draw_series(std::iter::once(Polygon::new(
            outline,
            colour.mix(0.2).filled(),
        )))
        .map_err(|e| format!("{e:?}"))?;
    chart
        .draw_series(LineSeries::new(
            t.iter().copied().zip(values.iter().copied()),
            colour.stroke_width(1),
        ))
        .map_err(|e| format!("{e:?}"))?
        .label(label)
        .legend(legend_line(colour));
    Ok(())
}

/// corrected − raw, arcmin (= −γ), per epoch of `s`.
fn correction_arcmin(s: &HeadingSeries) -> Vec<f64> {
    s.heading_deg
        .iter()
        .zip(&s.raw_deg)
        .map(|(h, r)| wrap_deg(h - r) * 60.0)
        .collect()
}

fn arcmin(v: &[f64], k: f64) -> Vec<f64> {
    v.iter().map(|s| s * 60.0 * k).collect()
}

fn correction(d: &LogData) -> Result<Figure> {
    let tracks: Vec<(&str, &HeadingSeries, RGBColor)> = [
        ("forward ± σ", &d.forward, FORWARD),
        ("smoothed ± σ", &d.smoothed, SMOOTHED),
    ]
    .into_iter()
    .filter(|(_, s, _)| !s.t_s.is_empty())
    .collect();
    let series: Vec<(Vec<f64>, Vec<f64>)> = tracks
        .iter()
        .map(|(_, s, _)| (correction_arcmin(s), arcmin(&s.sigma_deg, 1.0)))
        .collect();
    let y = range(series.iter().flat_map(|(c, s)| {
        c.iter()
            .zip(s)
            .flat_map(|(c, s)| [c - s, c + s])
            .collect::<Vec<_>>()
    }));
    let svg = svg((WIDTH, HEIGHT), |root| {
        let mut chart = time_chart(root, time_range(d), y, "corrected − raw, arcmin")?;
        for ((label, s, colour), (c, sigma)) in tracks.iter().zip(&series) {
            band_series(&mut chart, &s.t_s, c, sigma, *colour, label)?;
        }
        legend(&mut chart)?;
        Ok(())
    })?;
    Ok(Figure {
        name: "correction",
        caption: "Heading correction (corrected − raw heading = −γ) with its one-sigma band".into(),
        svg,
    })
}

fn innovations(d: &LogData) -> Result<Figure> {
    let u = &d.innovation;
    let y = range(u.components.iter().flatten().copied());
    let svg = svg((WIDTH, HEIGHT), |root| {
        let mut chart = time_chart(root, time_range(d), y, "innovation (m/s, m/s²)")?;
        for (k, c) in u.components.iter().enumerate() {
            let colour = COMPONENTS[k % COMPONENTS.len()];
            chart
                .draw_series(
                    u.t_s
                        .iter()
                        .zip(c)
                        .map(|(t, v)| Circle::new((*t, *v), 1, colour.filled())),
                )
                .map_err(err)?
                .label(format!("component {k}"))
                .legend(move |(x, y)| Circle::new((x + 10, y), 3, colour.filled()));
        }
        legend(&mut chart)?;
        Ok(())
    })?;
    Ok(Figure {
        name: "innovations",
        caption: format!(
            "Innovations y − H x⁻ of the {} updates, per component in the model's measurement order",
            u.messages
        ),
        svg,
    })
}

fn nis(d: &LogData) -> Result<Figure> {
    let u = &d.innovation;
    let dim = u.components.len().max(1);
    let bound = dgkf_filter::gate::nis_threshold(SIGMA_99, dim).unwrap_or(f64::NAN);
    let floor = 1e-3;
    let top = u
        .nis
        .iter()
        .chain(u.rejected.iter().map(|(_, n)| n))
        .chain(u.gate_nis.iter())
        .copied()
        .chain([bound])
        .filter(|v| v.is_finite())
        .fold(1.0f64, f64::max)
        * 2.0;
    let tr = time_range(d);
    let svg = svg((WIDTH, HEIGHT), |root| {
        let mut chart = ChartBuilder::on(root)
            .margin(10)
            .x_label_area_size(40)
            .y_label_area_size(65)
            .build_cartesian_2d(tr.clone(), (floor..top).log_scale())
            .map_err(err)?;
        chart
            .configure_mesh()
            .x_desc("time since the first epoch, s")
            .y_desc("NIS")
            .draw()
            .map_err(err)?;
        chart
            .draw_series(
                u.t_s
                    .iter()
                    .zip(&u.nis)
                    .map(|(t, n)| Circle::new((*t, n.max(floor)), 1, FORWARD.filled())),
            )
            .map_err(err)?
            .label("NIS")
            .legend(|(x, y)| Circle::new((x + 10, y), 3, FORWARD.filled()));
        let line = |v: f64| vec![(tr.start, v), (tr.end, v)];
        chart
            .draw_series(LineSeries::new(line(dim as f64), BLACK.stroke_width(1)))
            .map_err(err)?
            .label(format!("its mean if consistent: {dim}"))
            .legend(legend_line(BLACK));
        chart
            .draw_series(LineSeries::new(line(bound), BOUND.stroke_width(1)))
            .map_err(err)?
            .label(format!("χ²({dim}) 99 %: {bound:.2}"))
            .legend(legend_line(BOUND));
        if let Some(g) = u.gate_nis.filter(|g| g.is_finite()) {
            chart
                .draw_series(LineSeries::new(line(g), SMOOTHED.stroke_width(2)))
                .map_err(err)?
                .label(format!("gate: {g:.2}"))
                .legend(legend_line(SMOOTHED));
        }
        if !u.rejected.is_empty() {
            chart
                .draw_series(
                    u.rejected
                        .iter()
                        .map(|(t, n)| Cross::new((*t, n.max(floor)), 4, SMOOTHED.stroke_width(2))),
                )
                .map_err(err)?
                .label("rejected")
                .legend(|(x, y)| Cross::new((x + 10, y), 4, SMOOTHED.stroke_width(2)));
        }
        legend(&mut chart)?;
        Ok(())
    })?;
    let mean = if u.messages > 0 {
        u.nis_sum / u.messages as f64
    } else {
        f64::NAN
    };
    Ok(Figure {
        name: "nis",
        caption: format!(
            "Normalised innovation squared (mean {mean:.2} for dimension {dim}), the χ² bound{}",
            if u.gate_nis.is_some() {
                " and the gate"
            } else {
                "; the gate is off"
            }
        ),
        svg,
    })
}

fn outages(d: &LogData) -> Vec<(f64, f64)> {
    let t0 = d.t0_ns.unwrap_or(0) as f64 * 1e-9;
    d.report
        .as_ref()
        .and_then(|r| r["gnss"]["outages_s"].as_array().cloned())
        .unwrap_or_default()
        .iter()
        .filter_map(|w| Some((w[0].as_f64()? - t0, w[1].as_f64()? - t0)))
        .collect()
}

fn gnss(d: &LogData) -> Result<Figure> {
    let u = &d.innovation;
    let outages = outages(d);
    let svg =
        svg((WIDTH, 200), |root| {
            let mut chart = ChartBuilder::on(root)
                .margin(10)
                .x_label_area_size(40)
                .y_label_area_size(80)
                .build_cartesian_2d(time_range(d), -0.5f64..3.5f64)
                .map_err(err)?;
            chart
                .configure_mesh()
                .disable_y_mesh()
                .y_labels(4)
                .y_label_formatter(&|y| {
                    match y.round() as i64 {
                        0 => "measured",
                        1 => "rejected",
                        2 => "coasted",
                        3 => "outage",
                        _ => "",
                    }
                    .to_string()
                })
                .x_desc("time since the first epoch, s")
                .draw()
                .map_err(err)?;
            chart
                .draw_series(u.t_s.iter().map(|t| {
                    PathElement::new(vec![(*t, -0.3), (*t, 0.3)], FORWARD.stroke_width(1))
                }))
                .map_err(err)?;
            chart
                .draw_series(u.rejected.iter().map(|(t, _)| {
                    PathElement::new(vec![(*t, 0.7), (*t, 1.3)], SMOOTHED.stroke_width(2))
                }))
                .map_err(err)?;
            chart
                .draw_series(
                    d.coasted_s
                        .iter()
                        .map(|t| PathElement::new(vec![(*t, 1.7), (*t, 2.3)], RAW.stroke_width(1))),
                )
                .map_err(err)?;
            chart
                .draw_series(
                    outages.iter().map(|(a, b)| {
                        Rectangle::new([(*a, 2.7), (*b, 3.3)], BLACK.mix(0.5).filled())
                    }),
                )
                .map_err(err)?;
            Ok(())
        })?;
    Ok(Figure {
        name: "gnss",
        caption: format!(
            "GNSS accounting per epoch: {} measured, {} rejected by the gate, {} coasted, {} configured outages",
            u.messages.saturating_sub(u.rejected_count),
            u.rejected_count,
            d.coasted_count,
            outages.len()
        ),
        svg,
    })
}

fn track(d: &LogData) -> Result<Figure> {
    let (w, h) = (WIDTH, 480u32);
    let xr = range(d.track_m.iter().map(|p| p.0));
    let yr = range(d.track_m.iter().map(|p| p.1));
    // Equal scales: widen the narrower span to the plot's aspect (label areas aside).
    let (pw, ph) = ((w - 90) as f64, (h - 60) as f64);
    let per_px = ((xr.end - xr.start) / pw).max((yr.end - yr.start) / ph);
    let (cx, cy) = ((xr.start + xr.end) / 2.0, (yr.start + yr.end) / 2.0);
    let xr = (cx - per_px * pw / 2.0)..(cx + per_px * pw / 2.0);
    let yr = (cy - per_px * ph / 2.0)..(cy + per_px * ph / 2.0);
    let svg = svg((w, h), |root| {
        let mut chart = ChartBuilder::on(root)
            .margin(10)
            .x_label_area_size(40)
            .y_label_area_size(70)
            .build_cartesian_2d(xr, yr)
            .map_err(err)?;
        chart
            .configure_mesh()
            .x_desc("east of the first fix, m")
            .y_desc("north, m")
            .draw()
            .map_err(err)?;
        chart
            .draw_series(LineSeries::new(
                d.track_m.iter().copied(),
                FORWARD.stroke_width(2),
            ))
            .map_err(err)?;
        if let Some(p) = d.track_m.first() {
            chart
                .draw_series(std::iter::once(Circle::new(*p, 5, BOUND.filled())))
                .map_err(err)?;
        }
        Ok(())
    })?;
    Ok(Figure {
        name: "track",
        caption: format!(
            "The track (/dgkf/pose, the best estimate), {} points, from the first fix (green)",
            d.track_m.len()
        ),
        svg,
    })
}

/// dgkf − truth, arcmin, at the epochs of `s` with a truth.
fn truth_error(d: &LogData, s: &HeadingSeries, raw: bool) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
    let (mut t, mut e, mut sig) = (Vec::new(), Vec::new(), Vec::new());
    for i in 0..s.t_s.len() {
        if let Some(truth) = truth_at(&d.truth, s.time_ns[i]) {
            let h = if raw { s.raw_deg[i] } else { s.heading_deg[i] };
            t.push(s.t_s[i]);
            e.push(wrap_deg(h - truth) * 60.0);
            sig.push(s.sigma_deg[i] * 60.0 * 3.0);
        }
    }
    (t, e, sig)
}

fn truth(d: &LogData) -> Result<Figure> {
    let fwd = truth_error(d, &d.forward, false);
    let smo = truth_error(d, &d.smoothed, false);
    let raw = truth_error(d, &d.forward, true);
    let y = range(
        [&fwd, &smo]
            .iter()
            .flat_map(|(_, e, s)| e.iter().zip(s).flat_map(|(e, s)| [e - s, e + s]))
            .chain(raw.1.iter().copied()),
    );
    let svg = svg((WIDTH, HEIGHT), |root| {
        let mut chart = time_chart(root, time_range(d), y, "heading − truth, arcmin")?;
        chart
            .draw_series(LineSeries::new(
                raw.0.iter().copied().zip(raw.1.iter().copied()),
                RAW.stroke_width(1),
            ))
            .map_err(err)?
            .label("raw")
            .legend(legend_line(RAW));
        for ((t, e, s), label, colour) in [
            (&fwd, "forward ± 3σ", FORWARD),
            (&smo, "smoothed ± 3σ", SMOOTHED),
        ] {
            if !t.is_empty() {
                band_series(&mut chart, t, e, s, colour, label)?;
            }
        }
        legend(&mut chart)?;
        Ok(())
    })?;
    let inside = fwd
        .1
        .iter()
        .zip(&fwd.2)
        .filter(|(e, s)| e.abs() <= **s)
        .count();
    Ok(Figure {
        name: "truth",
        caption: format!(
            "Heading error against the simulator's truth, with the filter's own ±3σ: the forward error is inside it at {inside} of {} plotted epochs",
            fwd.1.len()
        ),
        svg,
    })
}
