//! WebSocket robot sessions (`GET /v1/sessions/ws`): JSON text messages, each with a
//! `type`. The connection logic is generic over `Sink`/`Stream`, so tests can drive it
//! with plain channels.
//!
//! A control step runs on the async worker that reads the session's socket
//! ([`Controller::step`], which never searches); the plan a step asks for (a replan) and
//! the rest of that step, and every plan of `start` and `goal`, run on the blocking pool,
//! never on an async worker thread, so one robot's long replan does not delay another
//! robot's command.
//!
//! [`Controller::step`]: crate::local::Controller::step

use std::sync::Arc;
use std::time::{Duration, Instant};

use axum::extract::State;
use axum::extract::ws::{CloseFrame, Message, WebSocket, WebSocketUpgrade, close_code};
use axum::response::{IntoResponse, Response};
use futures_util::{Sink, SinkExt, Stream, StreamExt};
use tokio_util::sync::CancellationToken;

use super::AppState;
use super::error::ApiError;
use super::fleet::FleetMember;
use super::protocol::{Effect, Protocol};
use super::session::{ControllerSpec, SessionController};
use super::steps::{follow_map, map_change_replies, step_controller};
use super::store::StoredMap;
use super::validate::UpdateCaps;
use super::zones::unix_now_s;
use crate::geom::{Point2, Pose};
use crate::local::{Goal, Mode, Observation};
use crate::wire::{
    EndReason, ErrorCode, GoalBody, PathPoints, PoseBody, ServerMessage, SessionInfo, StartMessage,
    VelocityBody,
};

/// Close code: policy violation (message rate).
const CLOSE_POLICY: u16 = close_code::POLICY;
/// Close code: message too big.
const CLOSE_SIZE: u16 = close_code::SIZE;
/// Close code: going away (idle, shutdown).
const CLOSE_AWAY: u16 = close_code::AWAY;
/// Close code: normal (stop, ended by DELETE).
const CLOSE_NORMAL: u16 = close_code::NORMAL;
/// Close code: internal error.
const CLOSE_ERROR: u16 = close_code::ERROR;

/// How long a closing server waits for the client's close frame.
const CLOSE_HANDSHAKE: Duration = Duration::from_secs(1);

/// The limits of one connection, from the configuration.
#[derive(Clone, Copy, Debug)]
pub struct SessionLimits {
    /// Largest text message, bytes.
    pub max_message_bytes: usize,
    /// Sustained messages per second.
    pub messages_per_s: f64,
    /// Burst above the sustained rate.
    pub burst: f64,
    /// Silence after which the connection closes.
    pub idle: Duration,
    /// Longest wait to hand one message to the client.
    pub write_timeout: Duration,
    /// Control period assumed when an update carries no `dt`, seconds.
    pub default_dt_s: f64,
    /// The caps on what one update may carry.
    pub caps: UpdateCaps,
    /// Longest wait of a control step's replan for a session planning slot.
    pub replan_wait: Duration,
}

/// A token bucket: `rate` tokens per second, at most `burst` saved.
#[derive(Debug)]
struct TokenBucket {
    rate: f64,
    burst: f64,
    tokens: f64,
    last: Instant,
}

impl TokenBucket {
    fn new(rate: f64, burst: f64) -> Self {
        let burst = burst.max(1.0);
        Self { rate, burst, tokens: burst, last: Instant::now() }
    }

    fn take(&mut self, now: Instant) -> bool {
        let dt = now.saturating_duration_since(self.last).as_secs_f64();
        self.last = now;
        self.tokens = (self.tokens + dt * self.rate).min(self.burst);
        if self.tokens >= 1.0 {
            self.tokens -= 1.0;
            true
        } else {
            false
        }
    }
}

/// Read buffer of a session's socket, bytes (an update is a few hundred bytes).
pub const WS_READ_BUFFER_BYTES: usize = 8 << 10;

/// `GET /v1/sessions/ws`: upgrades to a robot session.
#[utoipa::path(get, path = "/v1/sessions/ws", tag = "sessions",
    description = include_str!("ws_protocol.md"),
    responses(
        (status = 101, description = "Switching protocols: the session runs over the WebSocket"),
        (status = 400, body = super::error::ErrorBody, description = "Not a WebSocket upgrade request (`bad_request`)"),
        (status = 401, body = super::error::ErrorBody),
        (status = 426, body = super::error::ErrorBody, description = "Upgrade to WebSocket required (`upgrade_required`)"),
        (status = 503, body = super::error::ErrorBody, description = "Too many open sessions"),
    ))]
pub async fn upgrade(State(state): State<AppState>, ws: WebSocketUpgrade) -> Response {
    if state.shutdown.is_cancelled() {
        return ApiError::Overloaded("the service is shutting down".into()).into_response();
    }
    // The slot is taken here, before the 101, and held for the connection's life: started
    // sessions and connections that have not sent `start` count alike, and no two
    // upgrades can take the last slot.
    let Ok(slot) = state.session_slots.clone().try_acquire_owned() else {
        return ApiError::Overloaded(format!(
            "{} sessions are open or opening, the limit; retry later",
            state.config.max_sessions
        ))
        .into_response();
    };
    let config = &state.config;
    // Tracked so that shutdown waits for the session to send its close frame.
    let token = state.tasks.token();
    ws.max_message_size(config.ws_max_message_bytes)
        .max_frame_size(config.ws_max_message_bytes)
        // tungstenite zero-fills its whole read buffer on every read (tungstenite-rs issue
        // 547): with the 128 KiB default that memset cost more than parsing a robot's
        // update. Larger messages are simply read in several pieces.
        .read_buffer_size(WS_READ_BUFFER_BYTES)
        .max_write_buffer_size(config.ws_write_buffer_bytes)
        .write_buffer_size(0)
        .on_upgrade(move |socket: WebSocket| async move {
            let _token = token;
            let _slot = slot;
            let (sink, stream) = socket.split();
            run(state, sink, stream).await;
        })
}

/// One connection, from the first message to the close frame.
pub async fn run<W, R, E>(state: AppState, mut sink: W, mut stream: R)
where
    W: Sink<Message> + Unpin + Send,
    R: Stream<Item = Result<Message, E>> + Unpin + Send,
    E: std::fmt::Display,
{
    let limits = state.session_limits();
    let protocol = Protocol::new(limits.default_dt_s, limits.caps);
    let mut session = Session { state: state.clone(), limits, protocol, active: None };
    let end = CancellationToken::new();
    let mut bucket = TokenBucket::new(limits.messages_per_s, limits.burst);
    let reason = loop {
        let next = tokio::select! {
            biased;
            _ = state.shutdown.cancelled() => break EndReason::Shutdown,
            _ = end.cancelled() => break EndReason::Deleted,
            next = tokio::time::timeout(limits.idle, stream.next()) => next,
        };
        let message = match next {
            Err(_) => break EndReason::IdleTimeout,
            Ok(None) => break EndReason::Closed,
            Ok(Some(Err(error))) => break read_error_reason(&error),
            Ok(Some(Ok(message))) => message,
        };
        let received = Instant::now();
        if !bucket.take(received) {
            break EndReason::RateLimited;
        }
        let text = match message {
            Message::Text(text) => text,
            Message::Binary(_) => {
                let reply = ServerMessage::error(
                    ErrorCode::InvalidMessage,
                    "binary messages are not supported",
                    None,
                );
                if !send(&mut sink, &reply, limits.write_timeout).await {
                    break EndReason::Closed;
                }
                continue;
            }
            Message::Close(_) => break EndReason::Closed,
            Message::Ping(_) | Message::Pong(_) => continue,
        };
        if text.len() > limits.max_message_bytes {
            break EndReason::TooLarge;
        }
        // A DELETE or the shutdown ends the session even while a step or a plan runs (that
        // work finishes on the blocking pool, bounded by its plan limits, and is dropped).
        let outcome = tokio::select! {
            biased;
            _ = state.shutdown.cancelled() => break EndReason::Shutdown,
            _ = end.cancelled() => break EndReason::Deleted,
            outcome = session.handle(text.as_str(), &end) => outcome,
        };
        if !send_all(&mut sink, &outcome.replies, limits.write_timeout).await {
            break EndReason::Closed;
        }
        if outcome.command_sent {
            state.metrics.record_command(received.elapsed());
        }
        if let Some(reason) = outcome.close {
            break reason;
        }
    };
    if let Some(active) = &session.active {
        state.sessions.remove(&active.id, reason);
        tracing::info!(session = active.id, ?reason, "session closed");
    }
    close_connection(&mut sink, &mut stream, close_frame(reason), limits.write_timeout).await;
}

/// The close frame that ends a session for `reason`: none when the client closed.
fn close_frame(reason: EndReason) -> Option<(u16, &'static str)> {
    Some(match reason {
        EndReason::Closed => return None,
        EndReason::Stopped => (CLOSE_NORMAL, "stopped"),
        EndReason::Deleted => (CLOSE_NORMAL, "session ended by the server"),
        EndReason::IdleTimeout => (CLOSE_AWAY, "idle timeout"),
        EndReason::Shutdown => (CLOSE_AWAY, "server shutting down"),
        EndReason::RateLimited => (CLOSE_POLICY, "message rate limit exceeded"),
        EndReason::TooLarge => (CLOSE_SIZE, "message too large"),
        EndReason::Error => (CLOSE_ERROR, "internal error"),
    })
}

/// Why a read error ends the session: a message over the size limit (close 1009), or
/// the connection is gone.
fn read_error_reason(error: &impl std::fmt::Display) -> EndReason {
    let text = error.to_string();
    tracing::debug!(%text, "websocket read error");
    if text.contains("too long") || text.contains("Space limit") {
        EndReason::TooLarge
    } else {
        EndReason::Closed
    }
}

/// Sends the close frame, if any, and waits for the client's (dropping what it still
/// sends), then closes the sink.
pub(super) async fn close_connection<W, R, E>(
    sink: &mut W,
    stream: &mut R,
    close: Option<(u16, &'static str)>,
    timeout: Duration,
) where
    W: Sink<Message> + Unpin + Send,
    R: Stream<Item = Result<Message, E>> + Unpin + Send,
{
    if let Some((code, reason)) = close {
        let frame = CloseFrame { code, reason: reason.into() };
        let _ = tokio::time::timeout(timeout, sink.send(Message::Close(Some(frame)))).await;
        // The closing handshake: read (and drop) what the client still sends until its
        // close frame, so closing with unread data does not reset the connection before
        // the client has read ours.
        let _ = tokio::time::timeout(CLOSE_HANDSHAKE, async {
            while let Some(Ok(message)) = stream.next().await {
                if matches!(message, Message::Close(_)) {
                    break;
                }
            }
        })
        .await;
    }
    let _ = tokio::time::timeout(timeout, sink.close()).await;
}

/// Sends every reply in order; false when one cannot be sent.
async fn send_all<W: Sink<Message> + Unpin>(
    sink: &mut W,
    replies: &[ServerMessage],
    timeout: Duration,
) -> bool {
    for reply in replies {
        if !send(sink, reply, timeout).await {
            return false;
        }
    }
    true
}

/// Sends one message as JSON text within `timeout`; false when it cannot be sent.
pub(super) async fn send<W: Sink<Message> + Unpin, T: serde::Serialize>(
    sink: &mut W,
    message: &T,
    timeout: Duration,
) -> bool {
    let text = match serde_json::to_string(message) {
        Ok(text) => text,
        Err(_) => return false,
    };
    matches!(tokio::time::timeout(timeout, sink.send(Message::Text(text.into()))).await, Ok(Ok(())))
}

/// What handling one message produced.
#[derive(Default)]
struct Outcome {
    replies: Vec<ServerMessage>,
    command_sent: bool,
    close: Option<EndReason>,
}

impl Outcome {
    fn reply(message: ServerMessage) -> Self {
        Self { replies: vec![message], ..Self::default() }
    }

    /// The session ends with an internal error (1011), after `replies`.
    fn internal(replies: Vec<ServerMessage>) -> Self {
        Self { replies, close: Some(EndReason::Error), ..Self::default() }
    }
}

/// A started session's controller and registry id, its place in its map's fleet, and the
/// map it drives on with the revision of the zones its controller has.
struct Active {
    id: String,
    controller: Option<Box<dyn SessionController>>,
    fleet: FleetMember,
    map: Arc<StoredMap>,
    revision: u64,
}

/// The shell of one session: runs the [`Protocol`]'s effects (store lookups, plans on
/// the blocking pool, control steps, the registry, the metrics).
struct Session {
    state: AppState,
    limits: SessionLimits,
    protocol: Protocol,
    active: Option<Active>,
}

impl Session {
    async fn handle(&mut self, text: &str, end: &CancellationToken) -> Outcome {
        match self.protocol.on_text(text) {
            Effect::Reply(message) => Outcome::reply(message),
            Effect::Start(start) => self.start(start, end).await,
            Effect::Step { observation, pose } => self.step(observation, pose).await,
            Effect::SetGoal { from, goal } => self.set_goal(from, goal).await,
            Effect::Stop => Outcome { close: Some(EndReason::Stopped), ..Outcome::default() },
        }
    }

    async fn start(&mut self, start: StartMessage, end: &CancellationToken) -> Outcome {
        let Some(map) = self.state.store.get(&start.map_id) else {
            return Outcome::reply(Protocol::map_not_found(&start.map_id));
        };
        let plan = match self.protocol.check_start(start, map.map.grid()) {
            Ok(plan) => plan,
            Err(reply) => return Outcome::reply(reply),
        };
        let spec = ControllerSpec {
            map: map.map.clone(),
            start: plan.start.pose.into(),
            goal: plan.start.goal.into(),
            robot: plan.robot,
            planner: plan.start.planner.unwrap_or_default(),
            limits: self.state.plan_limits(None),
            heading_tolerance_rad: plan.heading_tolerance_rad,
            unknown_is_free: plan.start.unknown_is_free,
            obstacle_ttl_s: self.state.config.obstacle_ttl_s,
        };
        let factory = self.state.controllers.clone();
        let stored = map.clone();
        // The first plan runs on the zones in force, on the planning workers.
        let built = self.state.run_session_plan(move || {
            let (revision, planning) = stored.zones.planning_map(&stored.map, unix_now_s());
            factory(ControllerSpec { map: planning, ..spec }).map(|controller| (controller, revision))
        });
        let (controller, revision) = match built.await {
            Ok(Ok(built)) => built,
            Ok(Err(error)) => {
                return Outcome::reply(ServerMessage::error(
                    ErrorCode::from(&error),
                    error.to_string(),
                    None,
                ));
            }
            Err(error) => {
                return Outcome::reply(ServerMessage::error(error.code(), error.to_string(), None));
            }
        };
        let id = self.state.sessions.fresh_id();
        let info = SessionInfo {
            id: id.clone(),
            map_id: plan.start.map_id.clone(),
            pose: plan.start.pose,
            goal: plan.start.goal,
            mode: Mode::Track,
            updates: 0,
            velocity: VelocityBody::default(),
            command: None,
            local_goal: None,
            radius: plan.robot.radius_m,
        };
        let path = PathPoints::new(controller.global_path(), &plan.start.goal);
        self.state.sessions.insert(info, path, end.clone());
        self.state.metrics.record_session_started();
        tracing::info!(session = id, map = plan.start.map_id, "session started");
        let robot = (plan.start.priority.unwrap_or(0), plan.robot.radius_m);
        let goal = Point2::new(plan.start.goal.x, plan.start.goal.y);
        let pose = Pose::from(plan.start.pose);
        let fleet = FleetMember::join(self.state.fleet.clone(), &plan.start.map_id, &id, robot, pose, goal);
        let started = self.protocol.on_started(plan, id.clone(), controller.global_path());
        self.active = Some(Active { id, controller: Some(controller), fleet, map, revision });
        Outcome::reply(started)
    }

    async fn step(&mut self, mut observation: Observation, pose: PoseBody) -> Outcome {
        let Some(active) = self.active.as_mut() else {
            return Outcome { close: Some(EndReason::Error), ..Outcome::default() };
        };
        let Some(mut controller) = active.controller.take() else {
            return Outcome { close: Some(EndReason::Error), ..Outcome::default() };
        };
        observation.peers = active.fleet.peers(observation.pose);
        observation.obstacles = active.fleet.obstacles(active.map.map.grid(), observation.pose.position());
        let here = observation.pose;
        let velocity = VelocityBody { v: observation.velocity.v_mps, w: observation.velocity.w_radps };
        let mut replies = Vec::new();
        let state = &self.state;
        if active.map.zones.changed_since(active.revision, unix_now_s()) {
            let map = active.map.clone();
            let followed =
                follow_map(state, self.limits.replan_wait, map, controller, observation.pose).await;
            let change;
            (controller, change) = match followed {
                Ok(pair) => pair,
                Err(error) => return self.step_failed(&error.to_string()),
            };
            if let Some(change) = change {
                active.revision = change.revision;
                replies.extend(map_change_replies(&self.protocol, &change));
            }
        }
        let (controller, output) =
            match step_controller(state, self.limits.replan_wait, controller, observation).await {
                Ok(pair) => pair,
                Err(error) => return self.step_failed(&error),
            };
        active.controller = Some(controller);
        active.fleet.announce(here, &output);
        let mode = output.mode();
        replies.extend(self.protocol.on_step(&output));
        record_paths(state, &active.id, &replies);
        let command = replies.iter().find_map(|reply| match reply {
            ServerMessage::Cmd { v, w, local_goal, .. } => Some((VelocityBody { v: *v, w: *w }, *local_goal)),
            _ => None,
        });
        state.sessions.update(&active.id, |info| {
            info.pose = pose;
            info.mode = mode;
            info.updates += 1;
            info.velocity = velocity;
            if let Some((sent, local_goal)) = command {
                info.command = Some(sent);
                info.local_goal = Some(local_goal);
            }
        });
        Outcome { replies, command_sent: true, close: None }
    }

    /// The step failed and the controller is lost: the session ends with an internal error.
    fn step_failed(&mut self, error: &str) -> Outcome {
        let id = self.active.as_ref().map_or("", |a| a.id.as_str());
        tracing::error!(session = id, %error, "control step failed");
        let seq = self.protocol.on_step_failed();
        let message = ServerMessage::error(ErrorCode::Internal, "the control step failed", seq);
        Outcome::internal(vec![message])
    }

    async fn set_goal(&mut self, from: Pose, goal: GoalBody) -> Outcome {
        let Some(active) = self.active.as_mut() else {
            return Outcome { close: Some(EndReason::Error), ..Outcome::default() };
        };
        let Some(mut controller) = active.controller.take() else {
            return Outcome { close: Some(EndReason::Error), ..Outcome::default() };
        };
        let replanned = self
            .state
            .run_session_plan(move || {
                let result = controller.set_goal(from, Goal::from(goal));
                let path = controller.global_path().to_vec();
                (controller, result, path)
            })
            .await;
        match replanned {
            Ok((controller, result, path)) => {
                active.controller = Some(controller);
                if result.is_ok() {
                    self.state.sessions.update(&active.id, |info| info.goal = goal);
                    active.fleet.set_goal(Point2::new(goal.x, goal.y));
                }
                let replies: Vec<_> = self
                    .protocol
                    .on_goal_set(result.as_ref().map(|()| path.as_slice()))
                    .into_iter()
                    .collect();
                record_paths(&self.state, &active.id, &replies);
                Outcome { replies, ..Outcome::default() }
            }
            Err(error) => {
                Outcome::internal(vec![ServerMessage::error(error.code(), error.to_string(), None)])
            }
        }
    }
}

/// Records the paths among a session's `replies` in the registry, which publishes them to
/// the map's fleet with their reasons.
fn record_paths(state: &AppState, id: &str, replies: &[ServerMessage]) {
    for reply in replies {
        if let ServerMessage::Path { reason, points, headings } = reply {
            let path = PathPoints { points: points.clone(), headings: headings.clone() };
            state.sessions.set_path(id, path, *reason);
        }
    }
}
