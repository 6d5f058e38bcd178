//! One control step of the local planner with the default sampling (`DwaParams::default`,
//! 3 s horizon at 0.1 s): with 1000 sensed points and 10 moving obstacles on a free map, and
//! in closed loops on the loadtest's routes over the bundled warehouse and fig7-a maps with
//! no sensed obstacles (what each robot session of `fusion-nav loadtest` costs the service).
//!
//! `worst_legal_update` is the dearest control step a session may legally ask for: the
//! fastest, widest legal robot (`service::validate::ROBOT_RANGES`), the most points and
//! tracks per update the default configuration allows, each update with fresh track ids
//! (so the navigator holds as many tracks as it keeps), the message validated as the server
//! does it; the global search of a replan is left out (it runs in a session planning slot,
//! bounded by its plan limits).
//!
//! `cargo bench --bench dwa`, `cargo bench --bench dwa -- worst_legal_update`

use std::sync::Arc;
use std::time::Duration;

use criterion::{Criterion, criterion_group, criterion_main};
use fusion_nav::geom::{Point2, Pose, Real, Vector2};
use fusion_nav::local::{
    Controller, DwaParams, DwaPlanner, DwaQuery, Goal, Mode, MovingObstacle, Navigator, NavigatorConfig,
    Observation, ObstacleField, PathWindow, PointIndex, RobotLimits, TrackObservation, VelocityCommand,
};
use fusion_nav::local::{PlanOutcome, Step};
use fusion_nav::map::OccupancyGrid;
use fusion_nav::plan::{PlanLimits, PlannerKind, PlanningMap};
use fusion_nav::service::Config;
use fusion_nav::service::session::ControllerSpec;
use fusion_nav::service::validate::{self, UpdateCaps, UpdateRules};
use fusion_nav::wire::{ObstaclesBody, PoseBody, RobotBody, TrackBody, UpdateMessage, VelocityBody};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// 1000 points in 40 clusters around the robot (1.5 to 5 m away, off the path along +x)
/// and 10 walkers 1.5 to 4 m away, moving in random directions at 0.2 to 0.8 m/s.
fn world(here: Point2) -> (Vec<Point2>, Vec<TrackObservation>) {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let mut points = Vec::with_capacity(1000);
    while points.len() < 1000 {
        let cx = here.x + rng.random_range(-4.0..5.0);
        let cy = here.y + rng.random_range(-4.0..4.0);
        if (cy - here.y).abs() < 0.8 || (Point2::new(cx, cy) - here).norm() < 1.5 {
            continue;
        }
        for _ in 0..25 {
            points.push(Point2::new(cx + rng.random_range(-0.2..0.2), cy + rng.random_range(-0.2..0.2)));
        }
    }
    let tracks = (0..10)
        .map(|i| {
            let a: Real = rng.random_range(0.0..std::f64::consts::TAU);
            let r: Real = rng.random_range(1.5..4.0);
            let b: Real = rng.random_range(0.0..std::f64::consts::TAU);
            let s: Real = rng.random_range(0.2..0.8);
            TrackObservation {
                id: format!("t{i}"),
                position: here + Vector2::new(a.cos(), a.sin()) * r,
                radius_m: 0.25,
                velocity: Some(Vector2::new(b.cos(), b.sin()) * s),
            }
        })
        .collect();
    (points, tracks)
}

/// CPU time this thread has run (`CLOCK_THREAD_CPUTIME_ID`).
fn thread_cpu_time() -> Duration {
    let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: `ts` is a valid, writable timespec for the duration of the call.
    let rc = unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    if rc != 0 {
        return Duration::ZERO;
    }
    Duration::new(ts.tv_sec as u64, ts.tv_nsec as u32)
}

/// A robot driving one of the loadtest's routes in a closed loop (exact unicycle steps of
/// 0.1 s, sent back to the start whenever it arrives): one step per iteration.
struct Drive {
    map: Arc<PlanningMap>,
    nav: Navigator,
    start: Pose,
    goal: Goal,
    pose: Pose,
    velocity: VelocityCommand,
}

impl Drive {
    /// From `start` to `goal` on the map file `path`, starting faced towards the goal.
    fn new(path: &str, start: Point2, goal: Point2) -> Self {
        let grid = fusion_nav::map::load(std::path::Path::new(path)).unwrap();
        let map = Arc::new(PlanningMap::new(grid));
        let to_goal = goal - start;
        let start = Pose::new(start.x, start.y, to_goal.y.atan2(to_goal.x));
        let goal = Goal { position: goal, theta: None };
        let nav = Navigator::new(map.clone(), start, goal, NavigatorConfig::default()).unwrap();
        Self { map, nav, start, goal, pose: start, velocity: VelocityCommand::default() }
    }

    fn step(&mut self) {
        let observation = Observation {
            dt_s: 0.1,
            pose: self.pose,
            velocity: self.velocity,
            points: vec![],
            tracks: vec![],
            peers: vec![],
            obstacles: Vec::new(),
        };
        let out = self.nav.step_inline(&observation);
        if matches!(out.mode(), Mode::Arrived | Mode::Failed) {
            self.nav =
                Navigator::new(self.map.clone(), self.start, self.goal, NavigatorConfig::default()).unwrap();
            (self.pose, self.velocity) = (self.start, VelocityCommand::default());
            return;
        }
        let (v, w, dt) = (out.command.v_mps, out.command.w_radps, 0.1);
        let p = self.pose;
        self.pose = Pose::new(p.x + v * p.theta.cos() * dt, p.y + v * p.theta.sin() * dt, p.theta + w * dt);
        self.velocity = out.command;
    }
}

fn bench(c: &mut Criterion) {
    // The loadtest's two routes: the warehouse's, and fig7-a's (its default; a 1 m grid).
    let routes = [
        ("warehouse", "maps/warehouse.yaml", Point2::new(2.0, 1.0), Point2::new(17.0, 13.0)),
        ("fig7-a", "maps/fig7-a.json", Point2::new(10.5, 2.5), Point2::new(31.5, 31.5)),
    ];
    for (name, path, start, goal) in routes {
        let mut drive = Drive::new(path, start, goal);
        c.bench_function(&format!("navigator step, {name} map closed loop, thread CPU time"), |b| {
            b.iter_custom(|iters| {
                let start = thread_cpu_time();
                for _ in 0..iters {
                    drive.step();
                }
                thread_cpu_time().saturating_sub(start)
            })
        });
    }

    let map = Arc::new(PlanningMap::new(OccupancyGrid::free(400, 200, 0.05, Point2::origin())));
    let start = Pose::new(5.0, 5.0, 0.0);
    let here = start.position();
    let (points, tracks) = world(here);
    let velocity = VelocityCommand { v_mps: 0.3, w_radps: 0.1 };

    let mut config = NavigatorConfig::default();
    config.replan.enabled = false; // a replan is a global search, not a control step
    config.recovery.enabled = false; // the same observation every step is no progress
    let goal = Goal { position: Point2::new(18.0, 5.0), theta: None };
    let mut nav = Navigator::new(map.clone(), start, goal, config).unwrap();
    let observation = Observation {
        dt_s: 0.1,
        pose: start,
        velocity,
        points: points.clone(),
        tracks: tracks.clone(),
        peers: Vec::new(),
        obstacles: Vec::new(),
    };
    c.bench_function("navigator step (default sampling, 30 steps, 1000 points, 10 tracks)", |b| {
        b.iter(|| std::hint::black_box(nav.step_inline(std::hint::black_box(&observation))))
    });
    // The same step timed in CPU time of the benchmark thread, so that other processes
    // sharing the machine's cores do not inflate it.
    c.bench_function("navigator step, thread CPU time", |b| {
        b.iter_custom(|iters| {
            let start = thread_cpu_time();
            for _ in 0..iters {
                std::hint::black_box(nav.step_inline(std::hint::black_box(&observation)));
            }
            thread_cpu_time().saturating_sub(start)
        })
    });

    let params = DwaParams::default();
    let limits = RobotLimits::default();
    let mut planner = DwaPlanner::new(params, limits);
    let moving: Vec<MovingObstacle> = tracks
        .iter()
        .map(|t| MovingObstacle::straight(t.position, t.velocity.unwrap(), t.radius_m))
        .collect();
    let path = PathWindow {
        points: (0..40).map(|i| Point2::new(4.5 + 0.1 * i as Real, 5.0)).collect(),
        s_m: (0..40).map(|i| 0.1 * i as Real).collect(),
    };
    let clearance = map.clearance(false);
    c.bench_function("point index", |b| {
        b.iter(|| {
            PointIndex::new(
                &points,
                here,
                params.reach_m(&limits),
                params.clearance_cap_m,
                params.point_grid_resolution_m,
                limits.radius_m + params.static_margin_m,
            )
        })
    });
    let empty = PointIndex::default();
    c.bench_function("dwa plan no points no tracks", |b| {
        b.iter(|| {
            let query = DwaQuery {
                pose: start,
                velocity,
                dt_s: 0.1,
                local_goal: Point2::new(6.0, 5.0),
                path: &path,
                speed_cap_mps: None,
                dynamic_gap_m: 0.3,
                path_weight_scale: 1.0,
            };
            let field = ObstacleField {
                map: Some(clearance),
                exact: Some(map.square_distance(false)),
                points: &empty,
                moving: &[],
            };
            std::hint::black_box(planner.plan(&query, &field))
        })
    });
    c.bench_function("dwa plan + point index (default sampling, 30 steps, 1000 points, 10 tracks)", |b| {
        b.iter(|| {
            let index = PointIndex::new(
                &points,
                here,
                params.reach_m(&limits),
                params.clearance_cap_m,
                params.point_grid_resolution_m,
                limits.radius_m + params.static_margin_m,
            );
            let query = DwaQuery {
                pose: start,
                velocity,
                dt_s: 0.1,
                local_goal: Point2::new(6.0, 5.0),
                path: &path,
                speed_cap_mps: None,
                dynamic_gap_m: 0.3,
                path_weight_scale: 1.0,
            };
            let field = ObstacleField {
                map: Some(clearance),
                exact: Some(map.square_distance(false)),
                points: &index,
                moving: &moving,
            };
            std::hint::black_box(planner.plan(&query, &field))
        })
    });
}

/// A worst legal update: `n_points` points 1 to 7 m around the robot (within its reach)
/// and `n_tracks` tracks with ids unique to `round`, 1 to 5 m away, at up to 2 m/s.
fn worst_update(round: usize, n_points: usize, n_tracks: usize) -> UpdateMessage {
    let mut rng = ChaCha8Rng::seed_from_u64(round as u64);
    let mut ring = |lo: Real, hi: Real| {
        let a: Real = rng.random_range(0.0..std::f64::consts::TAU);
        let r: Real = rng.random_range(lo..hi);
        (10.0 + r * a.cos(), 10.0 + r * a.sin(), a)
    };
    let points = (0..n_points).map(|_| ring(1.0, 7.0)).map(|(x, y, _)| [x, y]).collect();
    let tracks = (0..n_tracks)
        .map(|i| {
            let (x, y, a) = ring(1.0, 5.0);
            let id = format!("round-{round:05}-track-{i:03}");
            TrackBody { id, x, y, radius: 0.5, vx: Some(-2.0 * a.cos()), vy: Some(-2.0 * a.sin()) }
        })
        .collect();
    UpdateMessage {
        seq: round as u64 + 1,
        pose: PoseBody { x: 10.0, y: 10.0, theta: 0.0 },
        velocity: VelocityBody { v: 2.0, w: 0.0 },
        obstacles: ObstaclesBody { points, tracks },
        dt: Some(0.1),
    }
}

fn bench_worst_legal_update(c: &mut Criterion) {
    let config = Config::default();
    let robot = RobotBody {
        radius: Some(0.5),
        max_speed: Some(validate::ROBOT_MAX_SPEED_MPS.max),
        max_yaw_rate: Some(validate::ROBOT_MAX_YAW_RATE_RADPS.max),
        max_accel: Some(validate::ROBOT_MAX_ACCEL_MPS2.max),
        max_yaw_accel: Some(validate::ROBOT_MAX_YAW_ACCEL_RADPS2.max),
    }
    .apply(RobotLimits::default())
    .unwrap();
    let map = Arc::new(PlanningMap::new(OccupancyGrid::free(800, 400, 0.05, Point2::origin())));
    let spec = ControllerSpec {
        map: map.clone(),
        start: Pose::new(10.0, 10.0, 0.0),
        goal: Goal { position: Point2::new(38.0, 10.0), theta: None },
        robot,
        planner: PlannerKind::Improved,
        limits: PlanLimits::default(),
        heading_tolerance_rad: fusion_nav::wire::DEFAULT_HEADING_TOLERANCE_RAD,
        unknown_is_free: false,
        obstacle_ttl_s: fusion_nav::map::DEFAULT_OBSTACLE_TTL_S,
    };
    let mut nav = spec.navigator().unwrap();
    let caps = UpdateCaps {
        max_points: config.ws_max_points,
        max_tracks: config.ws_max_tracks,
        max_track_id_bytes: config.ws_max_track_id_bytes,
    };
    let rules = UpdateRules::new(map.grid(), robot, 0.1, caps);
    let updates: Vec<UpdateMessage> =
        (0..64).map(|round| worst_update(round, caps.max_points, caps.max_tracks)).collect();
    let mut round = 0;
    c.bench_function(
        "worst_legal_update (2 m/s robot, 2048 points, 64 fresh tracks, thread CPU time)",
        |b| {
            b.iter_custom(|iters| {
                let start = thread_cpu_time();
                for _ in 0..iters {
                    let observation = validate::observation(&updates[round % updates.len()], &rules).unwrap();
                    round += 1;
                    let mut step = nav.step(&observation);
                    let output = loop {
                        match step {
                            Step::Command(output) => break output,
                            Step::Plan(_) => step = nav.resume(&observation, PlanOutcome::NotRun),
                        }
                    };
                    std::hint::black_box(output);
                }
                thread_cpu_time().saturating_sub(start)
            })
        },
    );
}

criterion_group!(benches, bench, bench_worst_legal_update);
criterion_main!(benches);
