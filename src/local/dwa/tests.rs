//! Tests of the DWA's stages through the planner and its private helpers.

use super::heading::{angle_of, unwrapped_heading_error};
use super::path::{keep_for_box, nearest_of};
use super::window::sample_axis;
use super::*;
use crate::map::{CLEARANCE_OVER_CELLS, CLEARANCE_UNDER_CELLS, OccupancyGrid};

/// The heading error is the paper's end-heading angle for arcs that turn less than pi
/// past the goal's direction, and pi (the worst) for arcs that turn further, however
/// their end heading wraps round.
#[test]
fn heading_error_counts_the_turn_the_long_way_round() {
    use std::f64::consts::PI;
    let wrap = |a: Real| (a + PI).rem_euclid(2.0 * PI) - PI;
    for i in 0..=40 {
        for j in 0..=60 {
            let bearing = -3.1 + 6.2 * i as Real / 40.0;
            let turn = -4.5 + 9.0 * j as Real / 60.0;
            // A robot turning on the spot: the goal's direction from the end is the
            // bearing less the turn.
            let got = unwrapped_heading_error(turn, wrap(bearing - turn), bearing);
            let want = (bearing - turn).abs().min(PI);
            assert!((got - want).abs() < 1e-9, "bearing {bearing} turn {turn}: {got} vs {want}");
            if (bearing - turn).abs() <= PI {
                assert!((got - wrap(bearing - turn).abs()).abs() < 1e-9);
            }
        }
    }
}

/// A robot already turning hard to the right with the goal 100 degrees to its left: every
/// 3 s arc of the window turns the long way round (189 to 258 degrees), and the fastest
/// ends facing the goal. Equation 15's wrapped angle would score that arc nearly best;
/// here every such arc scores the worst heading.
#[test]
fn arcs_that_turn_the_long_way_round_score_the_worst_heading() {
    use std::f64::consts::PI;
    let limits = RobotLimits::default();
    let mut planner = DwaPlanner::new(DwaParams::default(), limits);
    let points = PointIndex::default();
    let path = PathWindow::default();
    let goal_dir = 100f64.to_radians();
    let query = DwaQuery {
        pose: Pose::new(0.0, 0.0, 0.0),
        velocity: VelocityCommand { v_mps: 0.0, w_radps: -1.4 },
        dt_s: 0.1,
        local_goal: Point2::new(5.0 * goal_dir.cos(), 5.0 * goal_dir.sin()),
        path: &path,
        speed_cap_mps: None,
        dynamic_gap_m: 0.3,
        path_weight_scale: 1.0,
    };
    let field = ObstacleField { map: None, exact: None, points: &points, moving: &[] };
    planner.plan(&query, &field);
    let fastest = planner
        .scratch
        .candidates
        .iter()
        .filter(|c| c.v.abs() < 0.06)
        .min_by(|a, b| a.w.total_cmp(&b.w))
        .unwrap();
    let end_dir = fastest.w * 3.0;
    let wrapped = (end_dir - goal_dir + PI).rem_euclid(2.0 * PI) - PI;
    assert!(wrapped.abs() < 10f64.to_radians(), "the fastest arc ends facing the goal");
    for c in &planner.scratch.candidates {
        assert!(c.w < -1.0, "{c:?}");
        assert!(c.heading < 1e-6, "a long-way arc scores {} (w {}, v {})", c.heading, c.w, c.v);
    }
}

#[test]
fn axis_sampling_includes_ends_and_zero() {
    let mut s = Vec::new();
    sample_axis(-1.0, 1.0, 4, None, true, &mut s);
    assert_eq!(s.len(), 5);
    assert!((s[0] + 1.0).abs() < 1e-12 && (s[3] - 1.0).abs() < 1e-12);
    assert!(s.iter().any(|x| x.abs() < 1e-12));
    sample_axis(0.0, 0.04, 100, Some(0.01), false, &mut s);
    assert_eq!(s.len(), 5);
}

#[test]
fn empty_intersection_brakes_as_hard_as_possible() {
    let limits = RobotLimits::paper();
    let w = DynamicWindow::new(&limits, VelocityCommand { v_mps: 2.0, w_radps: 0.0 }, 0.1);
    assert!((w.v_min_mps - 1.98).abs() < 1e-9 && (w.v_max_mps - 1.98).abs() < 1e-9);
}

#[test]
fn point_index_lower_bound_and_refinement() {
    let pts: Vec<Point2> = (0..50).map(|i| Point2::new(1.0 + 0.013 * i as Real, 0.37)).collect();
    let index = PointIndex::new(&pts, Point2::origin(), 2.0, 1.0, 0.05, 0.3);
    for i in 0..200 {
        let q = Point2::new(-0.5 + 0.0125 * i as Real, 0.1 + 0.003 * i as Real);
        let exact = index.exact_distance_m(q);
        let got = index.distance_m(q);
        assert!(got <= exact.min(1.0) + 1e-9, "{q:?}: {got} > {exact}");
        assert!(got >= exact.min(1.0) - 2.9 * 0.05, "{q:?}: {got} << {exact}");
        assert_eq!(got < 0.3, exact < 0.3, "{q:?}: {got} vs {exact}");
    }
}

/// On a coarse map the per-cell bounds straddle the contact threshold along a wall:
/// contacts must still be decided exactly, and the reported gap must be the exact one
/// within the per-cell value's error (at most `CLEARANCE_OVER_CELLS` over it and
/// `CLEARANCE_UNDER_CELLS` under). Both static passes: the
/// map-only lane (no sensed points) and the general one (a sensed point, 2 m behind the
/// robot, too far to matter but enough to select it).
#[test]
fn contacts_along_a_wall_are_decided_exactly() {
    let mut rows = vec!["..............."; 6];
    rows[3] = "###############"; // a wall across the map
    let grid = OccupancyGrid::from_ascii(&rows, 1.0);
    let clearance = ClearanceMap::new(&grid, false);
    let exact = SquareDistance::new(&grid, &clearance, false);
    let limits = RobotLimits::default();
    let mut planner = DwaPlanner::new(DwaParams::default(), limits);
    let path = PathWindow::default();
    for (gap_m, with_point) in [0.05, 0.1, 0.3].into_iter().flat_map(|g| [(g, false), (g, true)]) {
        // Drive along +x below the wall, `gap_m` from its surface.
        let (lo, _) = grid.bounds();
        let wall =
            (0..grid.height()).find(|&y| grid.is_blocked(crate::map::Cell::new(0, y as i32), false)).unwrap();
        let surface = lo.y + wall as Real;
        let pose = Pose::new(2.0, surface - limits.radius_m - gap_m, 0.0);
        let behind = [Point2::new(pose.x - 2.0, pose.y)];
        let points = if with_point {
            PointIndex::new(&behind, pose.position(), 3.0, 1.0, 0.05, 0.5)
        } else {
            PointIndex::default()
        };
        assert_eq!(points.is_empty(), !with_point);
        let query = DwaQuery {
            pose,
            velocity: VelocityCommand { v_mps: 0.3, w_radps: 0.0 },
            dt_s: 0.1,
            local_goal: Point2::new(12.0, pose.y),
            path: &path,
            speed_cap_mps: None,
            dynamic_gap_m: 0.3,
            path_weight_scale: 1.0,
        };
        let field =
            ObstacleField { map: Some(&clearance), exact: Some(&exact), points: &points, moving: &[] };
        let choice = planner.plan(&query, &field);
        assert!(choice.safe, "gap {gap_m}, point {with_point}: {choice:?}");
        // Roll the chosen command out and take the exact smallest gap.
        let (v, w) = (choice.command.v_mps, choice.command.w_radps);
        let (mut x, mut y, mut th) = (pose.x, pose.y, pose.theta);
        let mut smallest = DwaParams::default().clearance_cap_m;
        for _ in 0..30 {
            x += v * th.cos() * 0.1;
            y += v * th.sin() * 0.1;
            th += w * 0.1;
            smallest = smallest.min(exact.distance_m(Point2::new(x, y), 10.0) - limits.radius_m);
        }
        assert!(
            smallest >= DwaParams::default().static_margin_m,
            "gap {gap_m}, point {with_point}: touches ({smallest})"
        );
        let error = choice.static_gap_m - smallest;
        assert!(
            (-CLEARANCE_UNDER_CELLS..=CLEARANCE_OVER_CELLS).contains(&error),
            "gap {gap_m}, point {with_point}: {} vs {smallest}",
            choice.static_gap_m
        );
    }
}

/// The points kept for a box give every point of the box the full window's answer
/// (the first nearest point), on windows with uneven spacing, hairpins and repeats; so
/// do those kept, from them, for a box inside it.
#[test]
fn path_points_kept_for_a_box_give_the_same_nearest() {
    let mut rng = 0x2545_f491_4f6c_dd1d_u64;
    let mut uniform = move || {
        rng ^= rng << 13;
        rng ^= rng >> 7;
        rng ^= rng << 17;
        (rng >> 11) as Real / (1u64 << 53) as Real
    };
    let (mut kept, mut kept_s) = (Vec::new(), Vec::new());
    let (mut inner, mut inner_s) = (Vec::new(), Vec::new());
    for case in 0..300 {
        let mut window = PathWindow::default();
        let (mut q, mut s, mut heading) = (Point2::new(0.0, 0.0), 0.0, 0.0);
        for _ in 0..(1 + case % 60) {
            window.points.push(q);
            window.s_m.push(s);
            let step = if case % 7 == 0 { 0.0 } else { 0.02 + 0.08 * uniform() };
            heading += if case % 5 == 0 { 0.5 } else { 0.3 * (uniform() - 0.5) };
            q += Vector2::new(heading.cos(), heading.sin()) * step;
            s += step;
        }
        let lo = Point2::new(4.0 * uniform() - 1.0, 4.0 * uniform() - 2.0);
        let hi = lo + Vector2::new(uniform(), 0.5 * uniform()) * if case % 3 == 0 { 0.0 } else { 1.0 };
        window.candidates_for_box(lo, hi, &mut kept, &mut kept_s);
        assert!(!kept.is_empty() && kept.len() <= window.points.len());
        // A box inside, its points picked from those kept for the outer one.
        let (a, b) = (uniform(), uniform());
        let inner_lo = Point2::new(lo.x + (hi.x - lo.x) * a * 0.5, lo.y + (hi.y - lo.y) * b * 0.5);
        let inner_hi = Point2::new(hi.x - (hi.x - lo.x) * b * 0.5, hi.y - (hi.y - lo.y) * a * 0.5);
        keep_for_box(&kept, &kept_s, inner_lo, inner_hi, &mut inner, &mut inner_s);
        for _ in 0..30 {
            let p = Point2::new(lo.x + (hi.x - lo.x) * uniform(), lo.y + (hi.y - lo.y) * uniform());
            assert_eq!(window.nearest(p), nearest_of(&kept, &kept_s, p), "case {case}, {p:?}");
            let (u, v) = (uniform(), uniform());
            let p = Point2::new(
                inner_lo.x + (inner_hi.x - inner_lo.x) * u,
                inner_lo.y + (inner_hi.y - inner_lo.y) * v,
            );
            assert_eq!(window.nearest(p), nearest_of(&inner, &inner_s, p), "case {case}, inner {p:?}");
        }
    }
}

#[test]
fn angle_of_is_atan2_on_the_upper_half_plane() {
    let mut worst: Real = 0.0;
    for i in 0..=20_000 {
        let t = std::f64::consts::PI * i as Real / 20_000.0;
        for r in [1e-3, 1.0, 250.0] {
            let (y, x) = (r * t.sin(), r * t.cos());
            worst = worst.max((angle_of(y.abs(), x) - y.abs().atan2(x)).abs());
        }
    }
    assert!(worst < 2e-5, "{worst}");
    assert_eq!(angle_of(0.0, 0.0), 0.0);
}
