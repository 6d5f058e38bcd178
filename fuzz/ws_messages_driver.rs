// The body of the `ws_messages` fuzz target, shared with the corpus replay test
// (`tests/fuzz_ws_corpus.rs`) through `include!`: both run exactly this code.
//
// An input is one client message or a JSON array of them (at most `MAX_MESSAGES` are
// used). Each is parsed as the server parses it, validated with the server's public
// functions (`RobotBody::apply`, `validate::observation`), and each valid update drives
// one step of a navigator on the bundled fig7-a map from a fixed start. The command must
// lie inside the robot's limits.

use std::sync::{Arc, OnceLock};

use fusion_nav::geom::{Point2, Pose};
use fusion_nav::local::{Controller, Goal, Navigator, RobotLimits};
use fusion_nav::plan::{PlanLimits, PlannerKind, PlanningMap};
use fusion_nav::service::Config;
use fusion_nav::service::session::ControllerSpec;
use fusion_nav::service::validate::{self, UpdateCaps, UpdateRules};
use fusion_nav::wire::ClientMessage;

/// Most messages of one input that are driven.
const MAX_MESSAGES: usize = 8;

/// The bundled map, loaded once from `maps_dir`.
fn fuzz_map(maps_dir: &std::path::Path) -> Arc<PlanningMap> {
    static MAP: OnceLock<Arc<PlanningMap>> = OnceLock::new();
    MAP.get_or_init(|| {
        let grid = fusion_nav::map::load(&maps_dir.join("fig7-a.json")).expect("bundled map");
        Arc::new(PlanningMap::new(grid))
    })
    .clone()
}

/// A navigator for `robot` from the fixed start, with the service's defaults and bounded
/// searches.
fn fuzz_navigator(map: &Arc<PlanningMap>, robot: RobotLimits) -> Option<Navigator> {
    let spec = ControllerSpec {
        map: map.clone(),
        start: Pose::new(10.5, 2.5, 0.0),
        goal: Goal { position: Point2::new(31.5, 31.5), theta: None },
        robot,
        planner: PlannerKind::Improved,
        limits: PlanLimits {
            max_expansions: Some(200_000),
            timeout: Some(std::time::Duration::from_secs(2)),
        },
        heading_tolerance_rad: fusion_nav::wire::DEFAULT_HEADING_TOLERANCE_RAD,
        unknown_is_free: false,
        obstacle_ttl_s: fusion_nav::map::DEFAULT_OBSTACLE_TTL_S,
    };
    spec.navigator().ok()
}

/// Runs one fuzz input (see the file's header).
fn drive_ws_messages(data: &[u8], maps_dir: &std::path::Path) {
    let messages: Vec<ClientMessage> = match serde_json::from_slice::<ClientMessage>(data) {
        Ok(message) => vec![message],
        Err(_) => match serde_json::from_slice::<Vec<ClientMessage>>(data) {
            Ok(messages) => messages,
            Err(_) => return,
        },
    };
    let map = fuzz_map(maps_dir);
    let config = Config::default();
    let caps = UpdateCaps {
        max_points: config.ws_max_points,
        max_tracks: config.ws_max_tracks,
        max_track_id_bytes: config.ws_max_track_id_bytes,
    };
    let mut robot = RobotLimits::default();
    let mut navigator: Option<Navigator> = None;
    for message in messages.into_iter().take(MAX_MESSAGES) {
        match message {
            ClientMessage::Start(start) => {
                if let Ok(limits) = start.robot.unwrap_or_default().apply(RobotLimits::default()) {
                    robot = limits;
                    navigator = None;
                }
            }
            ClientMessage::Update(update) => {
                let rules = UpdateRules::new(map.grid(), robot, 0.1, caps);
                let Ok(observation) = validate::observation(&update, &rules) else { continue };
                if navigator.is_none() {
                    navigator = fuzz_navigator(&map, robot);
                }
                let Some(nav) = navigator.as_mut() else { return };
                let command = nav.step_inline(&observation).command;
                assert!(
                    command.v_mps >= robot.min_speed_mps - 1e-9
                        && command.v_mps <= robot.max_speed_mps + 1e-9,
                    "v {} outside the limits {robot:?}",
                    command.v_mps
                );
                assert!(
                    command.w_radps.abs() <= robot.max_yaw_rate_radps + 1e-9,
                    "w {} outside",
                    command.w_radps
                );
            }
            ClientMessage::Goal(_) | ClientMessage::Stop => {}
        }
    }
}
