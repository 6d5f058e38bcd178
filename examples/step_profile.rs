//! Drives one robot in a closed loop on a map, as a `fusion-nav loadtest` session does (no
//! sensed obstacles, exact unicycle steps of 0.1 s), and prints the thread CPU time per
//! `Navigator::step`, the modes, and a hash of every command (equal hashes: the same
//! decisions). For instruction counts, run it under callgrind:
//!
//! ```sh
//! cargo build --release --example step_profile
//! target/release/examples/step_profile maps/warehouse.yaml 3000
//! valgrind --tool=callgrind target/release/examples/step_profile maps/fig7-a.json 300
//! ```
//!
//! `FN_V` / `FN_W` override the DWA's speed and yaw-rate sample counts; `FN_ROBOTS=N` drives
//! N robots in lock-step, one step of each in turn. `FN_SCAN=B` sends each step a lidar scan
//! of B beams to 8 m ray-cast on the map from the robot's pose, as `loadtest --scan-beams B`
//! does (the cast itself is not timed).

use std::collections::BTreeMap;
use std::sync::Arc;

use fusion_nav::geom::{Point2, Pose};
use fusion_nav::local::{Controller, Goal, Mode, Navigator, NavigatorConfig, Observation, VelocityCommand};
use fusion_nav::plan::PlanningMap;

/// CPU time this thread has run, seconds (`CLOCK_THREAD_CPUTIME_ID`).
fn cpu_s() -> f64 {
    let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: `ts` is a valid, writable timespec for the duration of the call.
    unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    ts.tv_sec as f64 + ts.tv_nsec as f64 * 1e-9
}

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let file = args.get(1).map_or("maps/warehouse.yaml", String::as_str);
    let max_steps: usize = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(2000);
    // The loadtest's routes: fig7-a's default, and the warehouse's from the README.
    let (sx, sy, gx, gy) =
        if file.contains("fig7") { (10.5, 2.5, 31.5, 31.5) } else { (2.0, 1.0, 17.0, 13.0) };
    let map = Arc::new(PlanningMap::new(fusion_nav::map::load(std::path::Path::new(file))?));
    let mut config = NavigatorConfig::default();
    let samples = |name: &str| std::env::var(name).ok().and_then(|v| v.parse().ok());
    config.dwa.v_samples = samples("FN_V").unwrap_or(config.dwa.v_samples);
    config.dwa.w_samples = samples("FN_W").unwrap_or(config.dwa.w_samples);
    // FN_ROBOTS=N drives N robots in lock-step, one step of each in turn (as a service's
    // worker thread takes its sessions' steps): each keeps its own buffers, so this shows
    // what a cold cache costs a step. The hash and modes are those of the first robot.
    let robots: usize = samples("FN_ROBOTS").unwrap_or(1).max(1);
    let start = Pose::new(sx, sy, f64::atan2(gy - sy, gx - sx));
    let goal = Goal { position: Point2::new(gx, gy), theta: None };
    let lidar =
        samples("FN_SCAN").map(|beams: usize| fusion_nav::cli::loadtest::scan::Lidar::new(beams, 8.0));
    let mut fleet = Vec::with_capacity(robots);
    for _ in 0..robots {
        fleet.push((Navigator::new(map.clone(), start, goal, config)?, start, VelocityCommand::default()));
    }
    let (mut steps, mut cpu, mut hash) = (0usize, 0.0, 0u64);
    let mut modes = BTreeMap::new();
    let mut pose = start;
    'run: while steps < max_steps {
        for (i, (nav, pose_i, velocity)) in fleet.iter_mut().enumerate() {
            let mut scan = Vec::new();
            if let Some(lidar) = &lidar {
                lidar.scan(map.grid(), pose_i, &[], &mut scan);
            }
            let observation = Observation {
                dt_s: 0.1,
                pose: *pose_i,
                velocity: *velocity,
                points: scan.iter().map(|&[x, y]| Point2::new(x, y)).collect(),
                tracks: vec![],
                peers: vec![],
                obstacles: vec![],
            };
            let t0 = cpu_s();
            let out = nav.step_inline(&observation);
            cpu += cpu_s() - t0;
            *velocity = out.command;
            let (v, w, dt) = (velocity.v_mps, velocity.w_radps, 0.1);
            let p = *pose_i;
            *pose_i = Pose::new(p.x + v * p.theta.cos() * dt, p.y + v * p.theta.sin() * dt, p.theta + w * dt);
            if i == 0 {
                steps += 1;
                *modes.entry(format!("{:?}", out.mode())).or_insert(0) += 1;
                hash = hash.rotate_left(5) ^ v.to_bits() ^ w.to_bits().rotate_left(32);
                pose = *pose_i;
                if matches!(out.mode(), Mode::Arrived | Mode::Failed) {
                    break 'run;
                }
            }
        }
    }
    let per_step = cpu * 1e3 / (steps * robots).max(1) as f64;
    println!(
        "{file}: {steps} steps, {per_step:.3} ms/step, final ({:.2}, {:.2}) {modes:?} hash {hash:016x}",
        pose.x, pose.y
    );
    Ok(())
}
