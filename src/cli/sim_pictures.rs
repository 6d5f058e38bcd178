//! The files `fusion-nav sim --out DIR` writes for each run: the CSV time series and the
//! SVG pictures (the trajectory on the map, with metre axes and a scale bar, as in the
//! paper's Figures 8 and 10; the attitude angle of Figure 11; the linear and angular
//! velocity of Figure 12).

use std::fmt::Write as _;
use std::path::Path;

use anyhow::Context as _;

use crate::geom::{Point2, Real};
use crate::local::Mode;
use crate::sim::{ControllerKind, Outcome, Sample, Shape, Trace, World};
use crate::svg::{
    LegendEntry, LegendSymbol, LineChart, MAP_AXES_MARGINS, MapStyle, Series, Stroke, SvgCanvas,
};

/// Writes `<stem>.csv`, `<stem>-map.svg`, `<stem>-attitude.svg` and `<stem>-velocity.svg`.
pub(super) fn write_outputs(
    dir: &Path,
    stem: &str,
    world: &World,
    outcome: &Outcome,
    kind: ControllerKind,
) -> anyhow::Result<()> {
    let files = [
        (format!("{stem}.csv"), csv(world, &outcome.trace)),
        (format!("{stem}-map.svg"), map_svg(world, outcome, kind)),
        (format!("{stem}-attitude.svg"), attitude_svg(world, &outcome.trace, kind)),
        (format!("{stem}-velocity.svg"), velocity_svg(world, &outcome.trace, kind)),
    ];
    for (name, body) in files {
        let path = dir.join(name);
        std::fs::write(&path, body).with_context(|| format!("writing {}", path.display()))?;
    }
    Ok(())
}

/// The time series: one row per control step.
fn csv(world: &World, trace: &Trace) -> String {
    let mut s = String::from(
        "t_s,x_m,y_m,theta_rad,v_mps,w_radps,mode,goal_x_m,goal_y_m,dwa_safe,dwa_n_safe,dwa_n_sampled,dwa_static_gap_m,dwa_dynamic_gap_m",
    );
    for o in &world.dynamic {
        let _ = write!(s, ",{0}_x_m,{0}_y_m", o.id);
    }
    s.push('\n');
    for sample in &trace.samples {
        let p = &sample.pose;
        let _ = write!(
            s,
            "{:.2},{:.4},{:.4},{:.5},{:.4},{:.5},{},{:.4},{:.4}",
            sample.t_s,
            p.x,
            p.y,
            p.theta,
            sample.command.v_mps,
            sample.command.w_radps,
            sample.mode.name(),
            sample.local_goal.x,
            sample.local_goal.y
        );
        match &sample.dwa {
            Some(d) => {
                let _ = write!(
                    s,
                    ",{},{},{},{:.4},{:.4}",
                    u8::from(d.safe),
                    d.n_safe,
                    d.n_sampled,
                    d.static_gap_m,
                    d.dynamic_gap_m
                );
            }
            None => s.push_str(",,,,,"),
        }
        for q in &sample.obstacles {
            let _ = write!(s, ",{:.4},{:.4}", q.x, q.y);
        }
        s.push('\n');
    }
    s
}

/// Colour of a mode on the trajectory.
fn mode_color(mode: Mode) -> &'static str {
    match mode {
        Mode::Track => "#2ca02c",
        Mode::Wait => "#ff7f0e",
        Mode::Follow => "#9467bd",
        Mode::Evade => "#e377c2",
        Mode::Avoid => "#d62728",
        Mode::Recover => "#8c564b",
        Mode::Arrived | Mode::Failed => "#000000",
    }
}

const OBSTACLE_COLORS: [&str; 6] = ["#e6ab02", "#1b9e77", "#7570b3", "#e7298a", "#66a61e", "#a6761d"];

/// The trajectory picture: map, unknown obstacles (grey) and what the sensor saw of them,
/// moving obstacles' tracks with their positions every 10 s, the global path (and any
/// replans), and the driven trajectory coloured by mode, with the robot at the same times.
fn map_svg(world: &World, outcome: &Outcome, kind: ControllerKind) -> String {
    let grid = world.map.grid();
    let (min, max) = grid.bounds();
    let width_px = 720.0;
    let mut canvas = SvgCanvas::new(min, max, width_px, 20.0);
    let legend_rows = 2.0;
    let mut margins = canvas.margins();
    margins.top = 44.0;
    margins.left += MAP_AXES_MARGINS.left;
    margins.bottom = 24.0 + MAP_AXES_MARGINS.bottom + 18.0 * legend_rows;
    canvas.set_margins(margins);
    canvas.grid(grid, &MapStyle { grid_lines: None, ..MapStyle::default() });
    draw_unknown_static(&mut canvas, world);
    canvas.dots(&outcome.trace.sensed_points, 1.2, "#d62728");
    let samples = &outcome.trace.samples;
    // Global path, then replans.
    for (i, (_, path)) in outcome.trace.global_paths.iter().enumerate() {
        let stroke = if i == 0 {
            Stroke::dashed("#1f77b4", 2.0, "6 4")
        } else {
            Stroke::dashed("#9ecae1", 1.5, "3 3")
        };
        canvas.polyline(path, &stroke);
    }
    draw_moving_obstacles(&mut canvas, world, samples);
    draw_trajectory(&mut canvas, world, samples);
    let start = world.start.position();
    canvas.circle(start, 5.0, "#2ca02c", Some(&Stroke::solid("#000000", 1.0)));
    canvas.circle(world.goal.position, 5.0, "#d62728", Some(&Stroke::solid("#000000", 1.0)));
    canvas.text(margins.left, 26.0, &map_title(world, outcome, kind), 12.0, "start");
    canvas.map_axes();
    let y = margins.top + canvas.plot_height_px() + MAP_AXES_MARGINS.bottom + 8.0;
    canvas.legend(margins.left, y, canvas.plot_width_px(), &map_legend());
    canvas.finish()
}

/// The moving obstacles' snapshots are drawn every this many seconds, with the robot's
/// outline at the same times.
const SNAPSHOT_EVERY_S: Real = 10.0;

/// Whether a sample at `t_s` is a snapshot time.
fn is_snapshot(t_s: Real) -> bool {
    let k = (t_s / SNAPSHOT_EVERY_S).round();
    (t_s - k * SNAPSHOT_EVERY_S).abs() < 1e-6
}

/// The unknown static obstacles (the map does not hold them; the robot senses them).
fn draw_unknown_static(canvas: &mut SvgCanvas, world: &World) {
    let outline = Stroke::solid("#555555", 1.0);
    for shape in &world.unknown_static {
        match *shape {
            Shape::Circle { center, radius_m } => canvas.disc(center, radius_m, "#b0b0b0", Some(&outline)),
            Shape::Rect { .. } => {
                let corners = shape.corners().unwrap_or_default();
                let pts: String = corners
                    .iter()
                    .map(|&c| {
                        let (x, y) = canvas.to_px(c);
                        format!("{x:.1},{y:.1}")
                    })
                    .collect::<Vec<_>>()
                    .join(" ");
                canvas.raw(&format!(r##"<polygon points="{pts}" fill="#b0b0b0" stroke="#555555"/>"##));
            }
        }
    }
}

/// Each moving obstacle's track, with a disc and the time at each snapshot.
fn draw_moving_obstacles(canvas: &mut SvgCanvas, world: &World, samples: &[Sample]) {
    // Moving obstacles: tracks and snapshots.
    for (j, o) in world.dynamic.iter().enumerate() {
        let color = OBSTACLE_COLORS[j % OBSTACLE_COLORS.len()];
        let track: Vec<Point2> = samples.iter().filter_map(|s| s.obstacles.get(j).copied()).collect();
        canvas.polyline(&track, &Stroke::solid(color, 1.5));
        for s in samples.iter().filter(|s| is_snapshot(s.t_s)) {
            if let Some(&p) = s.obstacles.get(j) {
                canvas.disc(p, o.radius_m, color, Some(&Stroke::solid("#000000", 0.8)));
                canvas.text_at(p, &format!("{:.0}", s.t_s), 9.0, "middle");
            }
        }
        if let Some(&p) = track.first() {
            canvas.text_at(Point2::new(p.x + o.radius_m + 0.1, p.y - 0.1), &o.id, 10.0, "start");
        }
    }
}

/// The driven trajectory coloured by mode, the wait marks and the robot's snapshots.
fn draw_trajectory(canvas: &mut SvgCanvas, world: &World, samples: &[Sample]) {
    // One polyline per run of the same mode.
    let mut i = 0;
    while i + 1 < samples.len() {
        let mode = samples[i].mode;
        let mut j = i + 1;
        while j + 1 < samples.len() && samples[j].mode == mode {
            j += 1;
        }
        let pts: Vec<Point2> = samples[i..=j].iter().map(|s| s.pose.position()).collect();
        canvas.polyline(&pts, &Stroke::solid(mode_color(mode), 2.5));
        i = j;
    }
    // Where the robot stood still waiting (a wait run barely moves, so mark it).
    for pair in samples.windows(2) {
        if pair[1].mode == Mode::Wait && pair[0].mode != Mode::Wait {
            canvas.circle(
                pair[1].pose.position(),
                4.0,
                mode_color(Mode::Wait),
                Some(&Stroke::solid("#000000", 0.8)),
            );
        }
    }
    for s in samples.iter().filter(|s| is_snapshot(s.t_s)) {
        canvas.disc(s.pose.position(), world.robot.radius_m, "none", Some(&Stroke::solid("#000000", 1.0)));
    }
}

/// The picture's title: world, controller and the run's headline metrics.
fn map_title(world: &World, outcome: &Outcome, kind: ControllerKind) -> String {
    let m = &outcome.metrics;
    format!(
        "{} ({}): {} in {:.1} s, {} collisions, min gap dynamic {} m, static {:.2} m, heading change {:.0} deg",
        world.name,
        kind.name(),
        if m.reached { "reached" } else { m.end.name() },
        m.time_s,
        m.collisions,
        fmt_opt(m.min_distance_dynamic_m),
        m.min_clearance_static_m,
        m.heading_change_deg
    )
}

/// The legend of the map picture.
fn map_legend() -> Vec<LegendEntry> {
    let mut entries = vec![
        LegendEntry {
            symbol: LegendSymbol::Line(Stroke::dashed("#1f77b4", 2.0, "6 4")),
            label: "global path".into(),
        },
        LegendEntry {
            symbol: LegendSymbol::Line(Stroke::dashed("#9ecae1", 1.5, "3 3")),
            label: "replanned".into(),
        },
        LegendEntry {
            symbol: LegendSymbol::Swatch { fill: "#b0b0b0".into(), outline: "#555555".into() },
            label: "unknown static".into(),
        },
        LegendEntry { symbol: LegendSymbol::Dot { fill: "#d62728".into() }, label: "sensed".into() },
    ];
    for mode in [Mode::Track, Mode::Wait, Mode::Follow, Mode::Evade, Mode::Avoid, Mode::Recover] {
        entries.push(LegendEntry {
            symbol: LegendSymbol::Line(Stroke::solid(mode_color(mode), 2.5)),
            label: mode.name().into(),
        });
    }
    entries.push(LegendEntry {
        symbol: LegendSymbol::Line(Stroke::solid(OBSTACLE_COLORS[0], 1.5)),
        label: format!(
            "moving obstacles (discs every {SNAPSHOT_EVERY_S:.0} s, robot outline at the same times)"
        ),
    });
    entries
}

/// Heading over time, unwrapped, degrees (Figure 11).
fn attitude_svg(world: &World, trace: &Trace, kind: ControllerKind) -> String {
    let mut points = Vec::with_capacity(trace.samples.len());
    let mut unwrapped = trace.samples.first().map_or(0.0, |s| s.pose.theta);
    let mut prev = unwrapped;
    for s in &trace.samples {
        unwrapped += crate::geom::normalize_angle(s.pose.theta - prev);
        prev = s.pose.theta;
        points.push((s.t_s, unwrapped.to_degrees()));
    }
    LineChart {
        title: format!("{} ({}): attitude angle", world.name, kind.name()),
        x_label: "t (s)".into(),
        y_label: "heading (deg)".into(),
        series: vec![Series { name: "heading".into(), stroke: Stroke::solid("#1f77b4", 1.5), points }],
    }
    .render(640.0, 220.0)
}

/// Linear and angular velocity over time, stacked (Figure 12).
fn velocity_svg(world: &World, trace: &Trace, kind: ControllerKind) -> String {
    let v: Vec<(Real, Real)> = trace.samples.iter().map(|s| (s.t_s, s.command.v_mps)).collect();
    let w: Vec<(Real, Real)> =
        trace.samples.iter().map(|s| (s.t_s, s.command.w_radps.to_degrees())).collect();
    let top = LineChart {
        title: format!("{} ({}): linear velocity", world.name, kind.name()),
        x_label: "t (s)".into(),
        y_label: "v (m/s)".into(),
        series: vec![Series { name: "v".into(), stroke: Stroke::solid("#1f77b4", 1.5), points: v }],
    }
    .render(640.0, 200.0);
    let bottom = LineChart {
        title: format!("{} ({}): angular velocity", world.name, kind.name()),
        x_label: "t (s)".into(),
        y_label: "w (deg/s)".into(),
        series: vec![Series { name: "w".into(), stroke: Stroke::solid("#d62728", 1.5), points: w }],
    }
    .render(640.0, 200.0);
    stack_svgs(&[top, bottom])
}

/// Stacks complete SVG documents vertically into one (as nested `<svg>` elements).
fn stack_svgs(docs: &[String]) -> String {
    let size = |doc: &str, attr: &str| -> Real {
        let key = format!("{attr}=\"");
        doc.find(&key)
            .and_then(|i| doc[i + key.len()..].split('"').next().and_then(|v| v.parse().ok()))
            .unwrap_or(0.0)
    };
    let width = docs.iter().map(|d| size(d, "width")).fold(0.0, Real::max);
    let mut y = 0.0;
    let mut body = String::new();
    for doc in docs {
        let h = size(doc, "height");
        body.push_str(&doc.replacen("<svg ", &format!("<svg x=\"0\" y=\"{y}\" "), 1));
        y += h;
    }
    format!(
        "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{width}\" height=\"{y}\" viewBox=\"0 0 {width} {y}\">\n{body}</svg>\n"
    )
}

/// A distance to three decimals, or `-` when there is none (no moving obstacle came near).
pub(super) fn fmt_opt(d: Option<Real>) -> String {
    d.map_or_else(|| "-".to_string(), |d| format!("{d:.3}"))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim;

    /// The trajectory picture carries metre axes with ticks on both edges and a scale bar.
    #[test]
    fn the_map_picture_has_metre_axes_and_a_scale_bar() {
        let world = sim::scenario("head-on", 0).unwrap();
        let outcome =
            sim::run_navigator(&world, sim::navigator_config(&world, ControllerKind::Optimized)).unwrap();
        let svg = map_svg(&world, &outcome, ControllerKind::Optimized);
        for needle in [">x (m)<", ">y (m)<", ">-2<", ">20<", ">2 m<"] {
            assert!(svg.contains(needle), "{needle}");
        }
    }

    /// One row per sample, one column per header field, and the goal and DWA columns are
    /// what the controller reported.
    #[test]
    fn the_csv_has_a_column_for_every_field_the_local_goal_and_the_dwa() {
        let world = sim::scenario("same", 0).unwrap();
        let outcome =
            sim::run_navigator(&world, sim::navigator_config(&world, ControllerKind::Optimized)).unwrap();
        let text = csv(&world, &outcome.trace);
        let mut lines = text.lines();
        let header: Vec<&str> = lines.next().unwrap().split(',').collect();
        assert_eq!(
            header[..9],
            ["t_s", "x_m", "y_m", "theta_rad", "v_mps", "w_radps", "mode", "goal_x_m", "goal_y_m"]
        );
        assert_eq!(
            header[9..14],
            ["dwa_safe", "dwa_n_safe", "dwa_n_sampled", "dwa_static_gap_m", "dwa_dynamic_gap_m"]
        );
        assert_eq!(header.len(), 14 + 2 * world.dynamic.len());
        let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
        assert_eq!(rows.len(), outcome.trace.samples.len());
        for (row, sample) in rows.iter().zip(&outcome.trace.samples) {
            assert_eq!(row.len(), header.len());
            let gx: Real = row[7].parse().unwrap();
            let gy: Real = row[8].parse().unwrap();
            assert!((gx - sample.local_goal.x).abs() < 1e-4 && (gy - sample.local_goal.y).abs() < 1e-4);
            match &sample.dwa {
                Some(d) => {
                    assert_eq!(row[9], if d.safe { "1" } else { "0" });
                    assert_eq!(row[11].parse::<usize>().unwrap(), d.n_sampled);
                }
                None => assert!(row[9..14].iter().all(|f| f.is_empty())),
            }
        }
        // Most steps ran the DWA, and most of those found a trajectory meeting every constraint.
        let ran: Vec<_> = outcome.trace.samples.iter().filter_map(|s| s.dwa).collect();
        assert!(ran.len() > outcome.trace.samples.len() / 2);
        assert!(ran.iter().filter(|d| d.safe).count() > ran.len() / 2);
    }
}
