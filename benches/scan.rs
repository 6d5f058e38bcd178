//! The load test's lidar scan (`fusion-nav loadtest --scan-beams`): 180 beams over 360
//! degrees to 8 m, ray-cast through the bundled warehouse map (0.05 m cells) by
//! `map::cast_ray`, from 256 seeded poses on its free space (each where a 0.2 m robot
//! fits), one scan per iteration in turn. `walls` casts against the map alone; `fleet`
//! adds 20 discs (other robots and walkers) within 8 m of each pose, as a crowded fleet
//! gives, each tested against every beam.
//!
//! `cargo bench --bench scan`

use criterion::{Criterion, criterion_group, criterion_main};
use fusion_nav::cli::loadtest::scan::Lidar;
use fusion_nav::cli::loadtest::walkers::disc_is_free;
use fusion_nav::geom::{Point2, Pose, Real};
use fusion_nav::sim::Shape;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Seeded poses where a robot of radius 0.2 m fits, each with 20 discs around it.
fn poses(grid: &fusion_nav::map::OccupancyGrid) -> Vec<(Pose, Vec<Shape>)> {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let (min, max) = grid.bounds();
    let mut poses = Vec::new();
    while poses.len() < 256 {
        let p = Point2::new(rng.random_range(min.x..max.x), rng.random_range(min.y..max.y));
        if !disc_is_free(grid, p, 0.2) {
            continue;
        }
        let theta: Real = rng.random_range(-std::f64::consts::PI..std::f64::consts::PI);
        let discs = (0..20)
            .map(|_| {
                let a: Real = rng.random_range(0.0..std::f64::consts::TAU);
                let r: Real = rng.random_range(0.5..8.0);
                Shape::circle(p.x + r * a.cos(), p.y + r * a.sin(), 0.2)
            })
            .collect();
        poses.push((Pose::new(p.x, p.y, theta), discs));
    }
    poses
}

fn bench(c: &mut Criterion) {
    let grid = fusion_nav::map::load(std::path::Path::new("maps/warehouse.yaml")).expect("the warehouse map");
    let poses = poses(&grid);
    let lidar = Lidar::new(180, 8.0);
    let mut points = Vec::with_capacity(180);
    let mut group = c.benchmark_group("scan_warehouse_180_beams_8m");
    for (name, with_discs) in [("walls", false), ("fleet", true)] {
        let mut i = 0;
        group.bench_function(name, |b| {
            b.iter(|| {
                let (pose, discs) = &poses[i % poses.len()];
                i += 1;
                points.clear();
                lidar.scan(&grid, pose, if with_discs { discs } else { &[] }, &mut points);
                points.len()
            })
        });
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
