//! SVG figures of a trajectory (the paper figure set), rendered to a string.
//!
//! One SVG with six panels (the paper's figs. 5-8 and two more):
//! 1. on top, full width: the four signed rotor speeds over time against the dashed lines
//!    `+-max_rotor_speed` (a trajectory is flyable when every curve stays between them);
//! 2. the components of b3 over time;
//! 3. the chart-local yaw `psi`, its rate `psi'` and the body rates over time;
//! 4. the path seen from above (x-y), waypoints marked, start green, goal red;
//! 5. the path seen from the side (y-z), the same marks;
//! 6. the acceleration in the plane of motion (horizontal principal direction vs z''), with
//!    the free-fall point (0, -g) marked: the path crosses it at every posture switch.
//!
//! Every panel over time shows the posture zones (+/-) and chart zones (N/S) in two bands
//! at the top (and the `-` zones lightly behind the curves), free-fall switches as solid and
//! chart switches as dashed vertical lines, and a legend row below the curves.
//!
//! [`FigureData::from_trajectory`] samples the trajectory; [`render`] draws the data (plotters'
//! SVG backend into a string: text is written as `<text>` elements, no font files needed).

use crate::flatness::HybridTrajectory;
use crate::flatness::charts::ChartInterval;
use crate::model::mode::{Chart, Posture};
use crate::numerics::poly::locate;
use plotters::prelude::*;

/// Number of samples of the curves.
pub(crate) const SAMPLES: usize = 1200;

/// Everything the figure shows, sampled.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct FigureData {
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
    /// rad/s, the four signed rotor speeds at the samples.
    pub rotor_speeds: Vec<[f64; 4]>,
    /// rad/s, the vehicle's limit on |rotor speed|.
    pub max_rotor_speed: f64,
    /// The chart-local yaw at the samples: `[psi (rad), psi' (rad/s)]`.
    pub yaw: Vec<[f64; 2]>,
    /// rad/s, body rates at the samples.
    pub body_rate: Vec<[f64; 3]>,
}

impl FigureData {
    /// Samples `traj` at [`SAMPLES`] instants plus every knot (positions and accelerations
    /// from the segments, b3 from the full state).
    pub(crate) fn from_trajectory(traj: &HybridTrajectory, name: &str) -> FigureData {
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
        let mut rotor_speeds = Vec::with_capacity(t.len());
        let mut yaw = Vec::with_capacity(t.len());
        let mut body_rate = Vec::with_capacity(t.len());
        for (&ti, s) in t.iter().zip(traj.states(&t)) {
            let (j, tau) = locate(&traj.knots, ti);
            position.push(traj.segments[j].derivative(0, tau));
            acceleration.push(traj.segments[j].derivative(2, tau));
            b3.push(b3_of(s.quaternion));
            rotor_speeds.push(s.rotor_speeds);
            let y = traj.yaw_at(ti);
            yaw.push([y[0], y[1]]);
            body_rate.push(s.angular_velocity);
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
            rotor_speeds,
            max_rotor_speed: traj.vehicle.max_rotor_speed,
            yaw,
            body_rate,
        }
    }
}

/// `R(q) e3` of `[w, x, y, z]` (normalised first: read from a file).
pub(crate) fn b3_of(q: [f64; 4]) -> [f64; 3] {
    crate::numerics::quat::rotate(crate::numerics::quat::normalize(q), [0.0, 0.0, 1.0])
}

/// The figure of one trajectory as an SVG document.
pub fn figure_svg(traj: &HybridTrajectory, problem_name: &str) -> Result<String, String> {
    render(&FigureData::from_trajectory(traj, problem_name))
}

/// Width and height of the SVG, px.
pub(crate) const SIZE: (u32, u32) = (1500, 1500);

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
pub(crate) fn render(data: &FigureData) -> Result<String, String> {
    validate(data)?;
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, SIZE).into_drawing_area();
        root.fill(&WHITE).map_err(err)?;
        let root = root
            .titled(&format!("flipsnap: {}", data.name), ("sans-serif", 30))
            .map_err(err)?;
        // The rotor speeds first and full width (flyability is judged there), then b3 and
        // the yaw, then the path and the acceleration.
        let (top, rest) = root.split_vertically(SIZE.1 * 30 / 100);
        let (middle, bottom) = rest.split_vertically(SIZE.1 * 33 / 100);
        rotor_panel(&top, data)?;
        let mid = middle.split_evenly((1, 2));
        b3_panel(&mid[0], data)?;
        yaw_panel(&mid[1], data)?;
        let low = bottom.split_evenly((1, 3));
        path_panel(
            &low[0],
            data,
            (0, 1),
            "Path from above (x-y)",
            ("x [m]", "y [m]"),
        )?;
        path_panel(
            &low[1],
            data,
            (1, 2),
            "Path from the side (y-z)",
            ("y [m]", "z [m]"),
        )?;
        acceleration_panel(&low[2], data)?;
        root.present().map_err(err)?;
    }
    Ok(svg)
}

/// The data must have at least two samples, columns of equal length, a waypoint, and
/// finite values.
fn validate(data: &FigureData) -> Result<(), String> {
    let n = data.t.len();
    let lengths = [
        data.position.len(),
        data.acceleration.len(),
        data.b3.len(),
        data.rotor_speeds.len(),
        data.yaw.len(),
        data.body_rate.len(),
    ];
    if n < 2 || lengths.iter().any(|&l| l != n) {
        return Err("plot: expected at least two samples and columns of equal length".into());
    }
    if data.waypoints.is_empty() {
        return Err("plot: expected at least one waypoint".into());
    }
    let finite = |v: &[f64]| v.iter().all(|x| x.is_finite());
    if !finite(&data.t)
        || !data.position.iter().all(|p| finite(p))
        || !data.acceleration.iter().all(|p| finite(p))
        || !data.b3.iter().all(|p| finite(p))
        || !data.waypoints.iter().all(|p| finite(p))
        || !data.rotor_speeds.iter().all(|p| finite(p))
        || !data.yaw.iter().all(|p| finite(p))
        || !data.body_rate.iter().all(|p| finite(p))
        || !(data.max_rotor_speed.is_finite() && data.max_rotor_speed > 0.0)
    {
        return Err("plot: the trajectory has non-finite values".into());
    }
    Ok(())
}

type Area<'a> = DrawingArea<SVGBackend<'a>, plotters::coord::Shift>;

fn path_panel(
    area: &Area,
    d: &FigureData,
    (i, j): (usize, usize),
    title: &str,
    (xl, yl): (&str, &str),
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
    waypoint_marks(&mut chart, d, (i, j))?;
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

type Chart2d<'a, 'b> = ChartContext<
    'a,
    SVGBackend<'b>,
    Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
>;

/// Interior waypoints (dots), start (green) and goal (red) of a path view.
fn waypoint_marks(
    chart: &mut Chart2d,
    d: &FigureData,
    (i, j): (usize, usize),
) -> Result<(), String> {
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
    let colors = [
        RGBColor(200, 30, 30),
        RGBColor(20, 140, 20),
        RGBColor(30, 60, 200),
    ];
    let curves: Vec<Curve> = ["b3 x", "b3 y", "b3 z"]
        .iter()
        .enumerate()
        .map(|(i, name)| Curve {
            name,
            color: colors[i],
            values: d.b3.iter().map(|b| b[i]).collect(),
        })
        .collect();
    let panel = TimePanel {
        title: "b3 components, posture and chart zones",
        y_desc: "b3 component",
        range: (-1.1, 1.1),
        curves,
        limits: None,
    };
    time_panel(area, d, &panel)
}

/// The four signed rotor speeds against +-max_rotor_speed: the flyability test.
fn rotor_panel(area: &Area, d: &FigureData) -> Result<(), String> {
    let colors = [
        RGBColor(200, 30, 30),
        RGBColor(20, 140, 20),
        RGBColor(30, 60, 200),
        RGBColor(150, 60, 170),
    ];
    let names = [
        "rotor 1 (+b1)",
        "rotor 2 (+b2)",
        "rotor 3 (-b1)",
        "rotor 4 (-b2)",
    ];
    let curves: Vec<Curve> = (0..4)
        .map(|i| Curve {
            name: names[i],
            color: colors[i],
            values: d.rotor_speeds.iter().map(|s| s[i]).collect(),
        })
        .collect();
    let m = d.max_rotor_speed;
    let peak = d
        .rotor_speeds
        .iter()
        .flatten()
        .fold(m, |a, s| a.max(s.abs()));
    let panel = TimePanel {
        title: "Rotor speeds [rad/s] against +-max_rotor_speed (flyable inside)",
        y_desc: "rotor speed [rad/s]",
        range: (-1.05 * peak, 1.05 * peak),
        curves,
        limits: Some(m),
    };
    time_panel(area, d, &panel)
}

/// The chart-local yaw, its rate and the body rates.
fn yaw_panel(area: &Area, d: &FigureData) -> Result<(), String> {
    let colors = [
        RGBColor(0, 0, 0),
        RGBColor(120, 120, 120),
        RGBColor(200, 30, 30),
        RGBColor(20, 140, 20),
        RGBColor(30, 60, 200),
    ];
    let mut curves = vec![
        Curve {
            name: "yaw psi [rad]",
            color: colors[0],
            values: d.yaw.iter().map(|y| y[0]).collect(),
        },
        Curve {
            name: "psi' [rad/s]",
            color: colors[1],
            values: d.yaw.iter().map(|y| y[1]).collect(),
        },
    ];
    for (i, name) in ["omega x", "omega y", "omega z"].iter().enumerate() {
        curves.push(Curve {
            name,
            color: colors[2 + i],
            values: d.body_rate.iter().map(|w| w[i]).collect(),
        });
    }
    let (lo, hi) = range_of(curves.iter().flat_map(|c| c.values.iter().copied()), 1.0);
    let panel = TimePanel {
        title: "Yaw (chart-local) and body rates [rad/s]",
        y_desc: "rad, rad/s",
        range: (lo, hi),
        curves,
        limits: None,
    };
    time_panel(area, d, &panel)
}

/// One sampled curve of a time panel.
struct Curve<'a> {
    name: &'a str,
    color: RGBColor,
    values: Vec<f64>,
}

/// A panel over time: curves in `range`, the posture and chart bands above them, switch
/// instants as vertical lines, optional `+-limits` lines, a legend row below.
struct TimePanel<'a> {
    title: &'a str,
    y_desc: &'a str,
    range: (f64, f64),
    curves: Vec<Curve<'a>>,
    limits: Option<f64>,
}

/// Vertical layout of a time panel, from its data range `(lo, hi)`.
struct Layout {
    lo: f64,
    hi: f64,
    legend: f64,
    chart_band: (f64, f64),
    posture_band: (f64, f64),
}

impl Layout {
    fn new((lo, hi): (f64, f64)) -> Layout {
        let s = hi - lo;
        Layout {
            lo,
            hi,
            legend: lo - 0.16 * s,
            chart_band: (hi + 0.01 * s, hi + 0.1 * s),
            posture_band: (hi + 0.11 * s, hi + 0.2 * s),
        }
    }
    fn y_range(&self) -> (f64, f64) {
        let s = self.hi - self.lo;
        (self.lo - 0.3 * s, self.hi + 0.2 * s)
    }
}

fn time_panel(area: &Area, d: &FigureData, panel: &TimePanel) -> Result<(), String> {
    let (t0, end) = (d.t[0], *d.t.last().unwrap());
    let lay = Layout::new(panel.range);
    let (ylo, yhi) = lay.y_range();
    let (lo, hi) = (lay.lo, lay.hi);
    let mut chart = ChartBuilder::on(area)
        .caption(panel.title, ("sans-serif", 22))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(70)
        .build_cartesian_2d(t0..end, ylo..yhi)
        .map_err(err)?;
    let tick = move |y: &f64| {
        let eps = 1e-4 * (hi - lo);
        if *y >= lo - eps && *y <= hi + eps {
            format!("{y:.3}")
                .trim_end_matches('0')
                .trim_end_matches('.')
                .to_string()
        } else {
            String::new()
        }
    };
    chart
        .configure_mesh()
        .x_desc("t [s]")
        .y_desc(panel.y_desc)
        .label_style(("sans-serif", 14))
        .axis_desc_style(("sans-serif", 16))
        .light_line_style(RGBColor(240, 240, 240))
        .y_labels(12)
        .y_label_formatter(&tick)
        .draw()
        .map_err(err)?;
    zones(&mut chart, d, &lay)?;
    switch_lines(&mut chart, d, &lay)?;
    let mut legend: Vec<(&str, RGBColor, bool)> = Vec::new();
    if let Some(m) = panel.limits {
        for y in [m, -m] {
            chart
                .draw_series(DashedLineSeries::new(
                    [(t0, y), (end, y)],
                    10,
                    5,
                    BLACK.stroke_width(2),
                ))
                .map_err(err)?;
        }
    }
    for c in &panel.curves {
        chart
            .draw_series(LineSeries::new(
                d.t.iter().zip(&c.values).map(|(&t, &v)| (t, v)),
                c.color.stroke_width(2),
            ))
            .map_err(err)?;
        legend.push((c.name, c.color, false));
    }
    if panel.limits.is_some() {
        legend.push(("+-max_rotor_speed", BLACK, true));
    }
    legend.push(("free-fall switch", BLACK, false));
    legend.push(("chart switch", CHART_LINE, true));
    legend_row(&mut chart, (t0, end), lay.legend, &legend)
}

const CHART_LINE: RGBColor = RGBColor(200, 130, 0);

fn text_style(size: u32, h: plotters::style::text_anchor::HPos) -> TextStyle<'static> {
    ("sans-serif", size)
        .into_font()
        .color(&BLACK)
        .pos(plotters::style::text_anchor::Pos::new(
            h,
            plotters::style::text_anchor::VPos::Center,
        ))
}

/// Posture and chart bands above the curves (labelled), the `-` zones lightly shaded.
fn zones(chart: &mut Chart2d, d: &FigureData, lay: &Layout) -> Result<(), String> {
    let (band_p, band_c) = (lay.posture_band, lay.chart_band);
    for &(a, b, p) in &d.postures {
        let color = if p == Posture::Minus {
            MINUS_ZONE
        } else {
            PLUS_ZONE
        };
        if p == Posture::Minus {
            chart
                .draw_series(std::iter::once(Rectangle::new(
                    [(a, lay.lo), (b, lay.hi)],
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
    // Zone labels (consecutive zones of the same posture merged).
    let mut merged: Vec<(f64, f64, Posture)> = Vec::new();
    for &z in &d.postures {
        match merged.last_mut() {
            Some(last) if last.2 == z.2 => last.1 = z.1,
            _ => merged.push(z),
        }
    }
    let center = plotters::style::text_anchor::HPos::Center;
    let y_p = 0.5 * (band_p.0 + band_p.1);
    let y_c = 0.5 * (band_c.0 + band_c.1);
    chart
        .draw_series(merged.iter().map(|&(a, b, p)| {
            Text::new(
                format!("posture {p}"),
                (0.5 * (a + b), y_p),
                text_style(15, center),
            )
        }))
        .map_err(err)?;
    chart
        .draw_series(d.charts.iter().map(|c| {
            let at = (0.5 * (c.start + c.end), y_c);
            Text::new(format!("chart {}", c.chart), at, text_style(15, center))
        }))
        .map_err(err)?;
    Ok(())
}

/// Chart switches (dashed) and free-fall switches (solid) across the panel.
fn switch_lines(chart: &mut Chart2d, d: &FigureData, lay: &Layout) -> Result<(), String> {
    for w in d.charts.windows(2) {
        let ts = w[0].end;
        chart
            .draw_series(DashedLineSeries::new(
                [(ts, lay.lo), (ts, lay.chart_band.1)],
                6,
                4,
                CHART_LINE.stroke_width(2),
            ))
            .map_err(err)?;
    }
    for &ts in &d.switch_times {
        chart
            .draw_series(LineSeries::new(
                [(ts, lay.lo), (ts, lay.posture_band.1)],
                BLACK.stroke_width(2),
            ))
            .map_err(err)?;
    }
    Ok(())
}

/// A horizontal legend row at height `y`: `(name, colour, dashed)` items, evenly spread.
fn legend_row(
    chart: &mut Chart2d,
    (t0, end): (f64, f64),
    y: f64,
    items: &[(&str, RGBColor, bool)],
) -> Result<(), String> {
    let span = end - t0;
    let step = 0.98 / items.len() as f64;
    for (k, &(name, c, dashed)) in items.iter().enumerate() {
        let at = 0.01 + k as f64 * step;
        let (x0, x1) = (t0 + at * span, t0 + (at + 0.03) * span);
        if dashed {
            chart
                .draw_series(DashedLineSeries::new(
                    [(x0, y), (x1, y)],
                    6,
                    4,
                    c.stroke_width(2),
                ))
                .map_err(err)?;
        } else {
            chart
                .draw_series(LineSeries::new([(x0, y), (x1, y)], c.stroke_width(2)))
                .map_err(err)?;
        }
        let style = text_style(13, plotters::style::text_anchor::HPos::Left);
        chart
            .draw_series(std::iter::once(Text::new(
                name.to_string(),
                (x1 + 0.005 * span, y),
                style,
            )))
            .map_err(err)?;
    }
    Ok(())
}
