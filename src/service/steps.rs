//! A session's work off its socket loop: the control step (inline, under `catch_unwind`,
//! finished on the blocking pool when it asks for a plan) and the switch to a map whose
//! keep-out zones changed, each in a session planning slot waited for at most
//! `session_replan_wait_ms`, so one robot's plans never hold up another's commands.

use std::sync::Arc;
use std::time::Duration;

use super::AppState;
use super::protocol::Protocol;
use super::session::SessionController;
use super::store::StoredMap;
use super::zones::unix_now_s;
use crate::geom::{Point2, Pose};
use crate::local::{Observation, PathRequest, PlanOutcome, Step, StepOutput};
use crate::plan::PlanError;
use crate::wire::{ErrorCode, ServerMessage};

/// What following a changed map did: the revision taken, whether the controller
/// replanned (or why it could not), and its global path then.
pub(super) struct MapChange {
    pub(super) revision: u64,
    result: Result<bool, PlanError>,
    path: Vec<Point2>,
}

/// One control step: [`Controller::step`] on the async worker (under `catch_unwind`: a
/// panic ends this session only); a step that asks for a plan is finished by
/// [`finish_step`] on the blocking pool.
///
/// [`Controller::step`]: crate::local::Controller::step
pub(super) async fn step_controller(
    state: &AppState,
    wait: Duration,
    mut controller: Box<dyn SessionController>,
    observation: Observation,
) -> Result<(Box<dyn SessionController>, StepOutput), String> {
    let inline = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| controller.step(&observation)));
    match inline {
        Ok(Step::Command(output)) => Ok((controller, output)),
        Ok(Step::Plan(request)) => {
            finish_step(state, wait, controller, observation, request).await.map_err(|e| e.to_string())
        }
        Err(panic) => Err(PanicMessage(&panic).to_string()),
    }
}

/// Finishes a control step that asked for a plan, on the blocking pool, in a session
/// planning slot: runs the plan (and any the resumed step asks for next) and resumes the
/// step with it. When no slot frees within `wait`, the step is resumed without its plan
/// ([`PlanOutcome::NotRun`]: the old path; the navigator asks again next update), so a
/// robot's command never waits longer than `wait` for other sessions' plans.
async fn finish_step(
    state: &AppState,
    wait: Duration,
    mut controller: Box<dyn SessionController>,
    observation: Observation,
    mut request: PathRequest,
) -> Result<(Box<dyn SessionController>, StepOutput), tokio::task::JoinError> {
    let slot = tokio::time::timeout(wait, state.session_plan_slots.clone().acquire_owned()).await;
    tokio::task::spawn_blocking(move || {
        let permit = slot.ok().and_then(Result::ok);
        loop {
            let outcome =
                if permit.is_some() { PlanOutcome::Planned(request.run()) } else { PlanOutcome::NotRun };
            match controller.resume(&observation, outcome) {
                Step::Command(output) => return (controller, output),
                Step::Plan(next) => request = next,
            }
        }
    })
    .await
}

/// Switches the controller to the map's zones in force now, on the blocking pool in a
/// session planning slot (it may replan): what a step does first when the map's revision
/// moved on ([`MapZones::changed_since`](super::zones::MapZones::changed_since)). When no
/// slot frees within `wait`, nothing changes (`None`) and the next update tries again.
pub(super) async fn follow_map(
    state: &AppState,
    wait: Duration,
    map: Arc<StoredMap>,
    mut controller: Box<dyn SessionController>,
    from: Pose,
) -> Result<(Box<dyn SessionController>, Option<MapChange>), tokio::task::JoinError> {
    let Ok(Ok(permit)) = tokio::time::timeout(wait, state.session_plan_slots.clone().acquire_owned()).await
    else {
        return Ok((controller, None));
    };
    tokio::task::spawn_blocking(move || {
        let _permit = permit;
        let (revision, planning) = map.zones.planning_map(&map.map, unix_now_s());
        let result = controller.change_map(planning, from);
        let path = controller.global_path().to_vec();
        (controller, Some(MapChange { revision, result, path }))
    })
    .await
}

/// The messages of a map change: `path` (reason `map_changed`) when the controller
/// replanned, an `error` when no path keeps out of the new zones (the session goes on).
pub(super) fn map_change_replies(protocol: &Protocol, change: &MapChange) -> Option<ServerMessage> {
    match &change.result {
        Ok(true) => protocol.on_map_changed(&change.path),
        Ok(false) => None,
        Err(error) => Some(ServerMessage::error(
            ErrorCode::from(error),
            format!(
                "the map's keep-out zones changed (revision {}) and no new path keeps out of them: {error}; \
                 the robot keeps its path, and its local planner keeps out of the zones",
                change.revision
            ),
            None,
        )),
    }
}

/// A caught panic's message, for the log.
struct PanicMessage<'a>(&'a Box<dyn std::any::Any + Send>);

impl std::fmt::Display for PanicMessage<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let text = self
            .0
            .downcast_ref::<&str>()
            .copied()
            .or_else(|| self.0.downcast_ref::<String>().map(String::as_str));
        write!(f, "panicked: {}", text.unwrap_or("(no message)"))
    }
}
