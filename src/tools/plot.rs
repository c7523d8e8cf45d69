//! SVG figures of a trajectory (the paper figure set), rendered to a string.
//!
//! One SVG with four panels (paper figs. 5-8):
//! 1. the path seen from above (x-y), waypoints marked, start green, goal red;
//! 2. the path seen from the side (y-z), the same marks;
//! 3. the acceleration in the plane of motion (horizontal principal direction vs z''), with
//!    the free-fall point (0, -g) marked: the path crosses it at every posture switch;
//! 4. the components of b3 over time, the posture zones (+/-) and chart zones (N/S) shaded in
//!    two bands at the top (and the `-` zones lightly behind the curves), free-fall switches
//!    as solid and chart switches as dashed vertical lines.
//!
//! [`FigureData::from_trajectory`] samples the trajectory; [`render`] draws the data (plotters'
//! SVG backend into a string: text is written as `<text>` elements, no font files needed).

use crate::flatness::charts::ChartInterval;
use crate::flatness::HybridTrajectory;
use crate::model::mode::{Chart, Posture};
use crate::numerics::poly::locate;
use plotters::prelude::*;

/// Number of samples of the curves.
pub const SAMPLES: usize = 1200;

/// Everything the figure shows, sampled.
#[derive(Clone, Debug, PartialEq)]
pub struct FigureData {
    /// Problem name (the title).
    pub name: String,
    /// m/s^2.
    pub gravity: f64,
    /// s, sample instants (increasing, from 0 to the end).
    pub t: Vec<f64>,
    /// m, position at the samples.
    pub position: Vec<[f64; 3]>,
    /// m/s^2, acceleration at the samples.
    pub acceleration: Vec<[f64; 3]>,
    /// b3 = R(q) e3 at the samples.
    pub b3: Vec<[f64; 3]>,
    /// m, the waypoints (knot positions), start first, goal last.
    pub waypoints: Vec<[f64; 3]>,
    /// Posture zones `(start, end, posture)`, one per segment.
    pub postures: Vec<(f64, f64, Posture)>,
    /// Chart intervals.
    pub charts: Vec<ChartInterval>,
    /// s, instants of the free-fall switches (posture changes).
    pub switch_times: Vec<f64>,
}

impl FigureData {
    /// Samples `traj` at [`SAMPLES`] instants plus every knot (positions and accelerations
    /// from the segments, b3 from the full state).
    pub fn from_trajectory(traj: &HybridTrajectory, name: &str) -> FigureData {
        let end = traj.end_time();
        // The grid, without the points that (nearly) coincide with a knot, plus the knots
        // themselves (exactly: the free-fall switches are at knots).
        let tol = crate::numerics::time_tolerance(end);
        let mut t: Vec<f64> = (0..=SAMPLES)
            .map(|i| end * i as f64 / SAMPLES as f64)
            .filter(|&x| traj.knots.iter().all(|&k| (x - k).abs() > tol))
            .collect();
        t.extend(traj.knots.iter().copied());
        t.sort_by(|a, b| a.total_cmp(b));
        t.dedup();
        let mut position = Vec::with_capacity(t.len());
        let mut acceleration = Vec::with_capacity(t.len());
        let mut b3 = Vec::with_capacity(t.len());
        for &ti in &t {
            let (j, tau) = locate(&traj.knots, ti);
            position.push(traj.segments[j].derivative(0, tau));
            acceleration.push(traj.segments[j].derivative(2, tau));
            let q = traj.state(ti).quaternion;
            b3.push(b3_of(q));
        }
        let waypoints = traj
            .knots
            .iter()
            .map(|&k| {
                let (j, tau) = locate(&traj.knots, k);
                traj.segments[j].derivative(0, tau)
            })
            .collect();
        FigureData {
            name: name.to_string(),
            gravity: traj.gravity,
            t,
            position,
            acceleration,
            b3,
            waypoints,
            postures: traj
                .segments
                .iter()
                .enumerate()
                .map(|(j, s)| (traj.knots[j], traj.knots[j + 1], s.posture))
                .collect(),
            charts: traj.charts.clone(),
            switch_times: traj
                .switch_waypoints
                .iter()
                .filter_map(|&k| traj.knots.get(k).copied())
                .collect(),
        }
    }
}

/// `R(q) e3` of `[w, x, y, z]` (normalised first: read from a file).
pub fn b3_of(q: [f64; 4]) -> [f64; 3] {
    crate::numerics::quat::rotate(crate::numerics::quat::normalize(q), [0.0, 0.0, 1.0])
}

/// The figure of one trajectory as an SVG document.
pub fn figure_svg(traj: &HybridTrajectory, problem_name: &str) -> Result<String, String> {
    render(&FigureData::from_trajectory(traj, problem_name))
}

/// Width and height of the SVG, px.
pub const SIZE: (u32, u32) = (1400, 1000);

const MINUS_ZONE: RGBColor = RGBColor(220, 60, 60);
const PLUS_ZONE: RGBColor = RGBColor(60, 110, 220);
const S_ZONE: RGBColor = RGBColor(230, 170, 30);
const N_ZONE: RGBColor = RGBColor(120, 120, 120);
const START: RGBColor = RGBColor(0, 150, 0);
const GOAL: RGBColor = RGBColor(200, 0, 0);
const PATH: RGBColor = RGBColor(30, 30, 160);

fn err<E: std::fmt::Debug>(e: E) -> String {
    format!("plot: {e:?}")
}

/// Range `[lo, hi]` of the values padded by 8 % (and at least `min_span`), centred.
fn range_of(values: impl Iterator<Item = f64>, min_span: f64) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in values.filter(|v| v.is_finite()) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if !lo.is_finite() {
        return (-1.0, 1.0);
    }
    let span = (hi - lo).max(min_span) * 1.16;
    let mid = 0.5 * (lo + hi);
    (mid - 0.5 * span, mid + 0.5 * span)
}

/// Two ranges widened to the same span (equal scale on both axes of a path view).
fn equal_spans(a: (f64, f64), b: (f64, f64), aspect: f64) -> ((f64, f64), (f64, f64)) {
    let (sa, sb) = (a.1 - a.0, b.1 - b.0);
    // Want sa / sb == aspect (pixel width / height of the plotting area).
    let (sa2, sb2) = if sa / sb > aspect {
        (sa, sa / aspect)
    } else {
        (sb * aspect, sb)
    };
    let (ma, mb) = (0.5 * (a.0 + a.1), 0.5 * (b.0 + b.1));
    (
        (ma - 0.5 * sa2, ma + 0.5 * sa2),
        (mb - 0.5 * sb2, mb + 0.5 * sb2),
    )
}

/// The principal horizontal direction of the acceleration (unit, its larger component
/// positive) and its axis label.
fn principal_horizontal(acc: &[[f64; 3]], pos: &[[f64; 3]]) -> ([f64; 2], String) {
    let cov = |data: &[[f64; 3]]| {
        let n = data.len().max(1) as f64;
        let (mx, my) = (
            data.iter().map(|a| a[0]).sum::<f64>() / n,
            data.iter().map(|a| a[1]).sum::<f64>() / n,
        );
        let (mut sxx, mut sxy, mut syy) = (0.0, 0.0, 0.0);
        for a in data {
            let (dx, dy) = (a[0] - mx, a[1] - my);
            sxx += dx * dx;
            sxy += dx * dy;
            syy += dy * dy;
        }
        (sxx, sxy, syy)
    };
    let (mut sxx, mut sxy, mut syy) = cov(acc);
    if sxx + syy < 1e-12 {
        // No horizontal acceleration: the plane of the path (or y by default).
        (sxx, sxy, syy) = cov(pos);
    }
    let h = if sxx + syy < 1e-12 {
        [0.0, 1.0]
    } else {
        // Dominant eigenvector of [[sxx, sxy], [sxy, syy]].
        let angle = 0.5 * (2.0 * sxy).atan2(sxx - syy);
        let h = [angle.cos(), angle.sin()];
        if h[0].abs() >= h[1].abs() {
            if h[0] < 0.0 { [-h[0], -h[1]] } else { h }
        } else if h[1] < 0.0 {
            [-h[0], -h[1]]
        } else {
            h
        }
    };
    let label = if h[0].abs() > 0.999 {
        "x'' [m/s²]".to_string()
    } else if h[1].abs() > 0.999 {
        "y'' [m/s²]".to_string()
    } else {
        format!("acceleration along ({:.2}, {:.2}, 0) [m/s²]", h[0], h[1])
    };
    (h, label)
}

/// The legend corner with the fewest curve points near it (fractions of the plot ranges).
fn emptiest_corner(
    points: impl Iterator<Item = (f64, f64)>,
    xr: (f64, f64),
    yr: (f64, f64),
) -> SeriesLabelPosition {
    // Legend boxes take about 30 % of the width and 35 % of the height.
    let mut count = [0usize; 4]; // UL, UR, LL, LR
    for (x, y) in points {
        let u = (x - xr.0) / (xr.1 - xr.0);
        let v = (y - yr.0) / (yr.1 - yr.0);
        let left = u < 0.32;
        let right = u > 0.68;
        let top = v > 0.63;
        let bottom = v < 0.37;
        count[0] += (left && top) as usize;
        count[1] += (right && top) as usize;
        count[2] += (left && bottom) as usize;
        count[3] += (right && bottom) as usize;
    }
    let best = (0..4).min_by_key(|&k| count[k]).unwrap_or(0);
    [
        SeriesLabelPosition::UpperLeft,
        SeriesLabelPosition::UpperRight,
        SeriesLabelPosition::LowerLeft,
        SeriesLabelPosition::LowerRight,
    ][best]
        .clone()
}

/// Draws the figure (see the module doc).
pub fn render(data: &FigureData) -> Result<String, String> {
    let n = data.t.len();
    if n < 2 || data.position.len() != n || data.acceleration.len() != n || data.b3.len() != n {
        return Err("plot: expected at least two samples and columns of equal length".into());
    }
    if data.waypoints.is_empty() {
        return Err("plot: expected at least one waypoint".into());
    }
    let finite = |v: &[f64]| v.iter().all(|x| x.is_finite());
    if !data.t.iter().all(|x| x.is_finite())
        || !data.position.iter().all(|p| finite(p))
        || !data.acceleration.iter().all(|p| finite(p))
        || !data.b3.iter().all(|p| finite(p))
        || !data.waypoints.iter().all(|p| finite(p))
    {
        return Err("plot: the trajectory has non-finite values".into());
    }
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, SIZE).into_drawing_area();
        root.fill(&WHITE).map_err(err)?;
        let root = root
            .titled(&format!("flipsnap: {}", data.name), ("sans-serif", 30))
            .map_err(err)?;
        let panels = root.split_evenly((2, 2));
        path_panel(
            &panels[0],
            data,
            0,
            1,
            "Path from above (x-y)",
            "x [m]",
            "y [m]",
        )?;
        path_panel(
            &panels[1],
            data,
            1,
            2,
            "Path from the side (y-z)",
            "y [m]",
            "z [m]",
        )?;
        acceleration_panel(&panels[2], data)?;
        b3_panel(&panels[3], data)?;
        root.present().map_err(err)?;
    }
    Ok(svg)
}

type Area<'a> = DrawingArea<SVGBackend<'a>, plotters::coord::Shift>;

fn path_panel(
    area: &Area,
    d: &FigureData,
    i: usize,
    j: usize,
    title: &str,
    xl: &str,
    yl: &str,
) -> Result<(), String> {
    let xr = range_of(d.position.iter().chain(&d.waypoints).map(|p| p[i]), 0.5);
    let yr = range_of(d.position.iter().chain(&d.waypoints).map(|p| p[j]), 0.5);
    let (w, h) = area.dim_in_pixel();
    let aspect = (w as f64 - 90.0).max(1.0) / (h as f64 - 100.0).max(1.0);
    let (xr, yr) = equal_spans(xr, yr, aspect);
    let mut chart = ChartBuilder::on(area)
        .caption(title, ("sans-serif", 22))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(55)
        .build_cartesian_2d(xr.0..xr.1, yr.0..yr.1)
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc(xl)
        .y_desc(yl)
        .label_style(("sans-serif", 14))
        .axis_desc_style(("sans-serif", 16))
        .light_line_style(RGBColor(235, 235, 235))
        .draw()
        .map_err(err)?;
    chart
        .draw_series(LineSeries::new(
            d.position.iter().map(|p| (p[i], p[j])),
            PATH.stroke_width(2),
        ))
        .map_err(err)?
        .label("path")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], PATH.stroke_width(2)));
    let last = d.waypoints.len() - 1;
    chart
        .draw_series(
            d.waypoints
                .iter()
                .enumerate()
                .filter(|(k, _)| *k != 0 && *k != last)
                .map(|(_, p)| Circle::new((p[i], p[j]), 5, BLACK.filled())),
        )
        .map_err(err)?
        .label("waypoint")
        .legend(|(x, y)| Circle::new((x + 10, y), 5, BLACK.filled()));
    let s = d.waypoints[0];
    chart
        .draw_series(std::iter::once(TriangleMarker::new(
            (s[i], s[j]),
            9,
            START.filled(),
        )))
        .map_err(err)?
        .label("start")
        .legend(|(x, y)| TriangleMarker::new((x + 10, y), 7, START.filled()));
    let g = d.waypoints[last];
    chart
        .draw_series(std::iter::once(TriangleMarker::new(
            (g[i], g[j]),
            9,
            GOAL.filled(),
        )))
        .map_err(err)?
        .label("goal")
        .legend(|(x, y)| TriangleMarker::new((x + 10, y), 7, GOAL.filled()));
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font(("sans-serif", 14))
        .position(emptiest_corner(
            d.position.iter().chain(&d.waypoints).map(|p| (p[i], p[j])),
            xr,
            yr,
        ))
        .draw()
        .map_err(err)?;
    Ok(())
}

fn acceleration_panel(area: &Area, d: &FigureData) -> Result<(), String> {
    let (hd, xlabel) = principal_horizontal(&d.acceleration, &d.position);
    let pts: Vec<(f64, f64)> = d
        .acceleration
        .iter()
        .map(|a| (a[0] * hd[0] + a[1] * hd[1], a[2]))
        .collect();
    let xr = range_of(pts.iter().map(|p| p.0).chain([0.0]), 1.0);
    let yr = range_of(pts.iter().map(|p| p.1).chain([-d.gravity, 0.0]), 1.0);
    let mut chart = ChartBuilder::on(area)
        .caption("Acceleration in the plane of motion", ("sans-serif", 22))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(55)
        .build_cartesian_2d(xr.0..xr.1, yr.0..yr.1)
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc(xlabel)
        .y_desc("z'' [m/s²]")
        .label_style(("sans-serif", 14))
        .axis_desc_style(("sans-serif", 16))
        .light_line_style(RGBColor(235, 235, 235))
        .draw()
        .map_err(err)?;
    // Colour the curve by posture.
    let mut start = 0;
    let mut first = [true, true];
    while start < pts.len() - 1 {
        let p = posture_at(d, d.t[start]);
        let mut stop = start + 1;
        while stop < pts.len() - 1 && posture_at(d, d.t[stop]) == p {
            stop += 1;
        }
        let (color, name, k) = match p {
            Posture::Plus => (PLUS_ZONE, "posture +", 0),
            Posture::Minus => (MINUS_ZONE, "posture -", 1),
        };
        let series = chart
            .draw_series(LineSeries::new(
                pts[start..=stop].iter().copied(),
                color.stroke_width(2),
            ))
            .map_err(err)?;
        if first[k] {
            series.label(name).legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2))
            });
            first[k] = false;
        }
        start = stop;
    }
    chart
        .draw_series(std::iter::once(Cross::new(
            (0.0, -d.gravity),
            9,
            BLACK.stroke_width(3),
        )))
        .map_err(err)?
        .label("free fall (0, -g)")
        .legend(|(x, y)| Cross::new((x + 10, y), 6, BLACK.stroke_width(2)));
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font(("sans-serif", 14))
        .position(emptiest_corner(
            pts.iter().copied().chain([(0.0, -d.gravity)]),
            xr,
            yr,
        ))
        .draw()
        .map_err(err)?;
    Ok(())
}

fn posture_at(d: &FigureData, t: f64) -> Posture {
    // The zone that starts at or before t (an instant at a waypoint belongs to the next).
    d.postures
        .iter()
        .rev()
        .find(|z| z.0 <= t)
        .or(d.postures.first())
        .map(|z| z.2)
        .unwrap_or(Posture::Plus)
}

fn b3_panel(area: &Area, d: &FigureData) -> Result<(), String> {
    let end = *d.t.last().unwrap();
    let t0 = d.t[0];
    let span = end - t0;
    let (ylo, yhi) = (-1.75, 1.55);
    let mut chart = ChartBuilder::on(area)
        .caption("b3 components, posture and chart zones", ("sans-serif", 22))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(55)
        .build_cartesian_2d(t0..end, ylo..yhi)
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc("t [s]")
        .y_desc("b3 component")
        .label_style(("sans-serif", 14))
        .axis_desc_style(("sans-serif", 16))
        .light_line_style(RGBColor(240, 240, 240))
        .y_labels(12)
        .y_label_formatter(&|y| {
            if *y >= -1.0001 && *y <= 1.0001 {
                format!("{y:.1}")
            } else {
                String::new()
            }
        })
        .draw()
        .map_err(err)?;
    // Zones: light shading of the '-' posture behind the curves, and two bands on top.
    let (band_p, band_c) = ((1.35, 1.55), (1.13, 1.33));
    for &(a, b, p) in &d.postures {
        let color = if p == Posture::Minus {
            MINUS_ZONE
        } else {
            PLUS_ZONE
        };
        if p == Posture::Minus {
            chart
                .draw_series(std::iter::once(Rectangle::new(
                    [(a, -1.1), (b, 1.1)],
                    MINUS_ZONE.mix(0.10).filled(),
                )))
                .map_err(err)?;
        }
        chart
            .draw_series(std::iter::once(Rectangle::new(
                [(a, band_p.0), (b, band_p.1)],
                color.mix(0.35).filled(),
            )))
            .map_err(err)?;
    }
    for c in &d.charts {
        let color = if c.chart == Chart::S { S_ZONE } else { N_ZONE };
        chart
            .draw_series(std::iter::once(Rectangle::new(
                [(c.start, band_c.0), (c.end, band_c.1)],
                color.mix(0.35).filled(),
            )))
            .map_err(err)?;
    }
    let centered = || {
        ("sans-serif", 15)
            .into_font()
            .color(&BLACK)
            .pos(plotters::style::text_anchor::Pos::new(
                plotters::style::text_anchor::HPos::Center,
                plotters::style::text_anchor::VPos::Center,
            ))
    };
    // Zone labels (consecutive zones of the same posture merged).
    let mut zones: Vec<(f64, f64, Posture)> = Vec::new();
    for &z in &d.postures {
        match zones.last_mut() {
            Some(last) if last.2 == z.2 => last.1 = z.1,
            _ => zones.push(z),
        }
    }
    let y_p = 0.5 * (band_p.0 + band_p.1);
    let y_c = 0.5 * (band_c.0 + band_c.1);
    chart
        .draw_series(
            zones.iter().map(|&(a, b, p)| {
                Text::new(format!("posture {p}"), (0.5 * (a + b), y_p), centered())
            }),
        )
        .map_err(err)?;
    chart
        .draw_series(d.charts.iter().map(|c| {
            Text::new(
                format!("chart {}", c.chart),
                (0.5 * (c.start + c.end), y_c),
                centered(),
            )
        }))
        .map_err(err)?;
    // Chart switches (dashed) and free-fall switches (solid).
    let chart_line = RGBColor(200, 130, 0);
    for w in d.charts.windows(2) {
        let ts = w[0].end;
        chart
            .draw_series(DashedLineSeries::new(
                [(ts, -1.1), (ts, band_c.1)],
                6,
                4,
                chart_line.stroke_width(2),
            ))
            .map_err(err)?;
    }
    for &ts in &d.switch_times {
        chart
            .draw_series(LineSeries::new(
                [(ts, -1.1), (ts, band_p.1)],
                BLACK.stroke_width(2),
            ))
            .map_err(err)?;
    }
    let colors = [
        RGBColor(200, 30, 30),
        RGBColor(20, 140, 20),
        RGBColor(30, 60, 200),
    ];
    for (i, c) in colors.iter().enumerate() {
        chart
            .draw_series(LineSeries::new(
                d.t.iter().zip(&d.b3).map(|(&t, b)| (t, b[i])),
                c.stroke_width(2),
            ))
            .map_err(err)?;
    }
    // A horizontal legend row below the curves.
    let left = || {
        ("sans-serif", 14)
            .into_font()
            .color(&BLACK)
            .pos(plotters::style::text_anchor::Pos::new(
                plotters::style::text_anchor::HPos::Left,
                plotters::style::text_anchor::VPos::Center,
            ))
    };
    let y_l = -1.45;
    let items: [(&str, RGBColor, f64, bool); 5] = [
        ("b3 x", colors[0], 0.02, false),
        ("b3 y", colors[1], 0.17, false),
        ("b3 z", colors[2], 0.32, false),
        ("free-fall switch", BLACK, 0.47, false),
        ("chart switch", chart_line, 0.74, true),
    ];
    for (name, c, at, dashed) in items {
        let (x0, x1) = (t0 + at * span, t0 + (at + 0.045) * span);
        if dashed {
            chart
                .draw_series(DashedLineSeries::new(
                    [(x0, y_l), (x1, y_l)],
                    6,
                    4,
                    c.stroke_width(2),
                ))
                .map_err(err)?;
        } else {
            chart
                .draw_series(LineSeries::new([(x0, y_l), (x1, y_l)], c.stroke_width(2)))
                .map_err(err)?;
        }
        chart
            .draw_series(std::iter::once(Text::new(
                name.to_string(),
                (x1 + 0.01 * span, y_l),
                left(),
            )))
            .map_err(err)?;
    }
    Ok(())
}
