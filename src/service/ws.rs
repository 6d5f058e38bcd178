//! WebSocket robot sessions (`GET /v1/sessions/ws`): JSON text messages, each with a
//! `type`. The connection logic is generic over `Sink`/`Stream`, so tests can drive it
//! with plain channels.
//!
//! A control step runs on the async worker that reads the session's socket, up to its
//! first global search ([`Controller::step_until_search`], which never searches); a step
//! that has to search (a replan), and every plan of `start` and `goal`, runs on the
//! blocking pool, never on an async worker thread, so one robot's long replan does not
//! delay another robot's command.
//!
//! [`Controller::step_until_search`]: crate::local::Controller::step_until_search

use std::time::{Duration, Instant};

use axum::extract::State;
use axum::extract::ws::{CloseFrame, Message, WebSocket, WebSocketUpgrade, close_code};
use axum::response::{IntoResponse, Response};
use futures_util::{Sink, SinkExt, Stream, StreamExt};
use tokio_util::sync::CancellationToken;

use super::AppState;
use super::error::ApiError;
use super::session::{ControllerSpec, SessionController};
use super::validate::{UpdateCaps, UpdateRules, clamp_velocity, observation};
use crate::geom::Pose;
use crate::local::{Goal, Mode, Observation, PendingSearch, RobotLimits, StepOutput, StepProgress};
use crate::wire::ws::{goal_theta_error, heading_tolerance};
use crate::wire::{
    ClientMessage, ErrorCode, GoalBody, GoalMessage, PathPoints, PathReason, ServerMessage, SessionInfo,
    StartMessage, UpdateMessage,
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
    let mut session = Session { state: state.clone(), limits, active: None };
    let end = CancellationToken::new();
    let mut bucket = TokenBucket::new(limits.messages_per_s, limits.burst);
    let close: Option<(u16, &'static str)> = loop {
        let next = tokio::select! {
            biased;
            _ = state.shutdown.cancelled() => break Some((CLOSE_AWAY, "server shutting down")),
            _ = end.cancelled() => break Some((CLOSE_NORMAL, "session ended by the server")),
            next = tokio::time::timeout(limits.idle, stream.next()) => next,
        };
        let message = match next {
            Err(_) => break Some((CLOSE_AWAY, "idle timeout")),
            Ok(None) => break None,
            Ok(Some(Err(error))) => {
                let text = error.to_string();
                tracing::debug!(%text, "websocket read error");
                if text.contains("too long") || text.contains("Space limit") {
                    break Some((CLOSE_SIZE, "message too large"));
                }
                break None;
            }
            Ok(Some(Ok(message))) => message,
        };
        let received = Instant::now();
        if !bucket.take(received) {
            break Some((CLOSE_POLICY, "message rate limit exceeded"));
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
                    break None;
                }
                continue;
            }
            Message::Close(_) => break None,
            Message::Ping(_) | Message::Pong(_) => continue,
        };
        if text.len() > limits.max_message_bytes {
            break Some((CLOSE_SIZE, "message too large"));
        }
        // A DELETE or the shutdown ends the session even while a step or a plan runs (that
        // work finishes on the blocking pool, bounded by its plan limits, and is dropped).
        let outcome = tokio::select! {
            biased;
            _ = state.shutdown.cancelled() => break Some((CLOSE_AWAY, "server shutting down")),
            _ = end.cancelled() => break Some((CLOSE_NORMAL, "session ended by the server")),
            outcome = session.handle(text.as_str(), &end) => outcome,
        };
        let mut failed = false;
        for reply in &outcome.replies {
            if !send(&mut sink, reply, limits.write_timeout).await {
                failed = true;
                break;
            }
        }
        if failed {
            break None;
        }
        if outcome.command_sent {
            state.metrics.record_command(received.elapsed());
        }
        if let Some(close) = outcome.close {
            break Some(close);
        }
    };
    if let Some(active) = &session.active {
        state.sessions.remove(&active.id);
        tracing::info!(session = active.id, reason = close.map_or("client left", |c| c.1), "session closed");
    }
    if let Some((code, reason)) = close {
        let frame = CloseFrame { code, reason: reason.into() };
        let _ = tokio::time::timeout(limits.write_timeout, sink.send(Message::Close(Some(frame)))).await;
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
    let _ = tokio::time::timeout(limits.write_timeout, sink.close()).await;
}

async fn send<W: Sink<Message> + Unpin>(sink: &mut W, message: &ServerMessage, timeout: Duration) -> bool {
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
    close: Option<(u16, &'static str)>,
}

impl Outcome {
    fn reply(message: ServerMessage) -> Self {
        Self { replies: vec![message], ..Self::default() }
    }
}

struct Active {
    id: String,
    rules: UpdateRules,
    controller: Option<Box<dyn SessionController>>,
    last_seq: Option<u64>,
    last_pose: Pose,
    arrived: bool,
    /// The current goal (its `theta` gives the paths' last heading).
    goal: GoalBody,
}

struct Session {
    state: AppState,
    limits: SessionLimits,
    active: Option<Active>,
}

impl Session {
    async fn handle(&mut self, text: &str, end: &CancellationToken) -> Outcome {
        let value: serde_json::Value = match serde_json::from_str(text) {
            Ok(value) => value,
            Err(e) => {
                return Outcome::reply(ServerMessage::error(
                    ErrorCode::MalformedJson,
                    format!("not JSON: {e}"),
                    None,
                ));
            }
        };
        let seq = value.get("seq").and_then(|s| s.as_u64());
        let message = match ClientMessage::from_value(value) {
            Ok(message) => message,
            Err(e) => return Outcome::reply(ServerMessage::error(ErrorCode::InvalidMessage, e, seq)),
        };
        match message {
            ClientMessage::Start(start) => self.start(start, end).await,
            ClientMessage::Update(update) => self.update(update).await,
            ClientMessage::Goal(goal) => self.goal(goal).await,
            ClientMessage::Stop => Outcome { close: Some((CLOSE_NORMAL, "stopped")), ..Outcome::default() },
        }
    }

    async fn start(&mut self, start: StartMessage, end: &CancellationToken) -> Outcome {
        if self.active.is_some() {
            return Outcome::reply(ServerMessage::error(
                ErrorCode::AlreadyStarted,
                "the session has already started",
                None,
            ));
        }
        let Some(map) = self.state.store.get(&start.map_id) else {
            return Outcome::reply(ServerMessage::error(
                ErrorCode::MapNotFound,
                format!("no map with id `{}`", start.map_id),
                None,
            ));
        };
        let robot = match start.robot.unwrap_or_default().apply(RobotLimits::default()) {
            Ok(robot) => robot,
            Err(message) => {
                return Outcome::reply(ServerMessage::error(ErrorCode::InvalidRobot, message, None));
            }
        };
        let heading_tolerance_rad = match heading_tolerance(start.heading_tolerance) {
            Ok(tolerance) => tolerance,
            Err(message) => {
                return Outcome::reply(ServerMessage::error(ErrorCode::InvalidMessage, message, None));
            }
        };
        if let Some(message) = goal_theta_error(&start.goal) {
            return Outcome::reply(ServerMessage::error(ErrorCode::InvalidMessage, message, None));
        }
        let spec = ControllerSpec {
            map: map.map.clone(),
            start: start.pose.into(),
            goal: start.goal.into(),
            robot,
            planner: start.planner.unwrap_or_default(),
            limits: self.state.plan_limits(None),
            heading_tolerance_rad,
            unknown_is_free: start.unknown_is_free,
        };
        let factory = self.state.controllers.clone();
        let grid_rules = UpdateRules::new(map.map.grid(), robot, self.limits.default_dt_s, self.limits.caps);
        let built = self.state.run_session_plan(move || factory(spec)).await;
        let controller = match built {
            Ok(Ok(controller)) => controller,
            Ok(Err(error)) => {
                return Outcome::reply(ServerMessage::error(
                    ErrorCode::from(&error),
                    error.to_string(),
                    None,
                ));
            }
            Err(error) => {
                return Outcome::reply(ServerMessage::error(error.error_code(), error.to_string(), None));
            }
        };
        let id = self.state.sessions.fresh_id();
        let path = PathPoints::new(controller.global_path(), &start.goal);
        self.state.sessions.insert(
            SessionInfo {
                id: id.clone(),
                map_id: start.map_id.clone(),
                pose: start.pose,
                goal: start.goal,
                mode: Mode::Track,
                updates: 0,
            },
            end.clone(),
        );
        self.state.metrics.record_session_started();
        tracing::info!(session = id, map = start.map_id, "session started");
        self.active = Some(Active {
            id: id.clone(),
            rules: grid_rules,
            controller: Some(controller),
            last_seq: None,
            last_pose: start.pose.into(),
            arrived: false,
            goal: start.goal,
        });
        Outcome::reply(ServerMessage::Started { session_id: id, path })
    }

    async fn update(&mut self, update: UpdateMessage) -> Outcome {
        let seq = update.seq;
        let Some(active) = self.active.as_mut() else {
            return Outcome::reply(ServerMessage::error(
                ErrorCode::NotStarted,
                "send `start` first",
                Some(seq),
            ));
        };
        if let Some(last) = active.last_seq
            && seq <= last
        {
            return Outcome::reply(ServerMessage::error(
                ErrorCode::OutOfOrder,
                format!("seq {seq} is not after the last one, {last}"),
                Some(seq),
            ));
        }
        let observation = match observation(&update, &active.rules) {
            Ok(observation) => observation,
            Err(message) => {
                return Outcome::reply(ServerMessage::error(ErrorCode::InvalidMessage, message, Some(seq)));
            }
        };
        let Some(mut controller) = active.controller.take() else {
            return Outcome { close: Some((CLOSE_ERROR, "controller lost")), ..Outcome::default() };
        };
        let failed = |error: &dyn std::fmt::Display| {
            tracing::error!(session = active.id, %error, "control step failed");
            Outcome {
                replies: vec![ServerMessage::error(
                    ErrorCode::Internal,
                    "the control step failed",
                    Some(seq),
                )],
                close: Some((CLOSE_ERROR, "internal error")),
                ..Outcome::default()
            }
        };
        // The control step runs here, on the async worker, up to a global search; a step
        // that has to search is finished on the blocking pool. A panic ends this session
        // only (the controller is dropped with it).
        let inline = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
            controller.step_until_search(&observation)
        }));
        let (controller, output): (_, StepOutput) = match inline {
            Ok(StepProgress::Done(output)) => (controller, output),
            Ok(StepProgress::SearchDue(pending)) => {
                match finish_step(&self.state, self.limits.replan_wait, controller, observation, pending)
                    .await
                {
                    Ok(pair) => pair,
                    Err(error) => return failed(&error),
                }
            }
            Err(panic) => return failed(&PanicMessage(&panic)),
        };
        active.controller = Some(controller);
        active.last_seq = Some(seq);
        active.last_pose = update.pose.into();
        let mode = output.mode;
        self.state.sessions.update(&active.id, |info| {
            info.pose = update.pose;
            info.mode = mode;
            info.updates += 1;
        });
        let mut replies = Vec::with_capacity(2);
        if let Some(path) = &output.replanned {
            replies.push(ServerMessage::path(PathReason::Replan, path, &active.goal));
        }
        // The controller keeps its commands in the window of the (clamped) velocity, so this
        // clamp changes nothing but guarantees the limits on the wire whatever a controller does.
        let command = clamp_velocity(output.command, &active.rules.robot);
        replies.push(ServerMessage::Cmd {
            seq,
            v: command.v_mps,
            w: command.w_radps,
            mode,
            local_goal: [output.local_goal.x, output.local_goal.y],
        });
        if mode == Mode::Arrived && !active.arrived {
            replies.push(ServerMessage::Arrived { seq });
        }
        active.arrived = mode == Mode::Arrived;
        Outcome { replies, command_sent: true, close: None }
    }

    async fn goal(&mut self, message: GoalMessage) -> Outcome {
        let Some(active) = self.active.as_mut() else {
            return Outcome::reply(ServerMessage::error(ErrorCode::NotStarted, "send `start` first", None));
        };
        let Some(goal) = message.goal() else {
            return Outcome::reply(ServerMessage::error(
                ErrorCode::InvalidMessage,
                "a goal needs x and y",
                None,
            ));
        };
        if !(goal.x.is_finite() && goal.y.is_finite()) {
            return Outcome::reply(ServerMessage::error(
                ErrorCode::InvalidMessage,
                "goal must be finite",
                None,
            ));
        }
        if let Some(message) = goal_theta_error(&goal) {
            return Outcome::reply(ServerMessage::error(ErrorCode::InvalidMessage, message, None));
        }
        let from = message.pose.map(Pose::from).unwrap_or(active.last_pose);
        let Some(mut controller) = active.controller.take() else {
            return Outcome { close: Some((CLOSE_ERROR, "controller lost")), ..Outcome::default() };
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
            Ok((controller, Ok(()), path)) => {
                active.controller = Some(controller);
                active.arrived = false;
                active.goal = goal;
                self.state.sessions.update(&active.id, |info| info.goal = goal);
                Outcome::reply(ServerMessage::path(PathReason::Goal, &path, &goal))
            }
            Ok((controller, Err(error), _)) => {
                active.controller = Some(controller);
                Outcome::reply(ServerMessage::error(ErrorCode::from(&error), error.to_string(), None))
            }
            Err(error) => Outcome {
                replies: vec![ServerMessage::error(error.error_code(), error.to_string(), None)],
                close: Some((CLOSE_ERROR, "internal error")),
                ..Outcome::default()
            },
        }
    }
}

/// Finishes a control step that has to search, on the blocking pool, in a session planning
/// slot. When none frees within `wait`, the step is finished without its search (the old
/// path; the navigator retries the replan next update), so a robot's command never waits
/// longer than `wait` for other sessions' plans.
async fn finish_step(
    state: &AppState,
    wait: Duration,
    mut controller: Box<dyn SessionController>,
    observation: Observation,
    pending: PendingSearch,
) -> Result<(Box<dyn SessionController>, StepOutput), tokio::task::JoinError> {
    let slot = tokio::time::timeout(wait, state.session_plan_slots.clone().acquire_owned()).await;
    tokio::task::spawn_blocking(move || {
        let output = match slot {
            Ok(Ok(_permit)) => controller.finish_step(&observation, pending),
            _ => controller.finish_step_without_search(&observation, pending),
        };
        (controller, output)
    })
    .await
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
