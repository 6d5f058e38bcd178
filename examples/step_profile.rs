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
//! `FN_V` / `FN_W` override the DWA's speed and yaw-rate sample counts.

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
    let mut pose = Pose::new(sx, sy, f64::atan2(gy - sy, gx - sx));
    let goal = Goal { position: Point2::new(gx, gy), theta: None };
    let mut nav = Navigator::new(map, pose, goal, config)?;
    let mut velocity = VelocityCommand::default();
    let (mut steps, mut cpu, mut hash) = (0usize, 0.0, 0u64);
    let mut modes = BTreeMap::new();
    while steps < max_steps {
        let observation = Observation { dt_s: 0.1, pose, velocity, points: vec![], tracks: vec![] };
        let start = cpu_s();
        let out = nav.step(&observation);
        cpu += cpu_s() - start;
        steps += 1;
        *modes.entry(format!("{:?}", out.mode)).or_insert(0) += 1;
        velocity = out.command;
        hash = hash.rotate_left(5) ^ velocity.v_mps.to_bits() ^ velocity.w_radps.to_bits().rotate_left(32);
        let (v, w, dt) = (velocity.v_mps, velocity.w_radps, 0.1);
        pose = Pose::new(
            pose.x + v * pose.theta.cos() * dt,
            pose.y + v * pose.theta.sin() * dt,
            pose.theta + w * dt,
        );
        if matches!(out.mode, Mode::Arrived | Mode::Failed) {
            break;
        }
    }
    println!(
        "{file}: {steps} steps, {:.3} ms/step, final ({:.2}, {:.2}) {modes:?} hash {hash:016x}",
        cpu * 1e3 / steps.max(1) as f64,
        pose.x,
        pose.y
    );
    Ok(())
}
