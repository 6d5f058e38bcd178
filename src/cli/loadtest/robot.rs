//! One robot of `fusion-nav loadtest`: connects, sends `start`, then drives a unicycle
//! with the commands it gets, one `update` per period carrying what it senses
//! ([`super::scan::Sensors`]), and turns back on `arrived`. Its messages are the service's
//! own types ([`crate::wire`]), serialised and parsed as the service does.

use std::collections::VecDeque;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;

use futures_util::{SinkExt as _, StreamExt as _};
use tokio::time::Instant;
use tokio_tungstenite::tungstenite::Message;
use tokio_tungstenite::tungstenite::client::IntoClientRequest as _;

use super::scan::Sensors;
use super::{DRAIN_TIMEOUT, KEEPALIVE, START_TIMEOUT};
use crate::cli::plan::Coordinates;
use crate::wire::{
    ClientMessage, GoalBody, GoalMessage, ObstaclesBody, PoseBody, ServerMessage, StartMessage,
    UpdateMessage, VelocityBody,
};

/// Counters shared by the sessions, for the progress line.
#[derive(Debug, Default)]
pub(super) struct Live {
    pub(super) cmds: AtomicU64,
    pub(super) errors: AtomicU64,
}

/// One session's results.
#[derive(Debug, Default)]
pub(super) struct SessionOutcome {
    pub(super) started: bool,
    pub(super) connect_error: bool,
    pub(super) start_error: bool,
    pub(super) closed_early: bool,
    pub(super) updates: u64,
    pub(super) cmds: u64,
    pub(super) errors: u64,
    pub(super) unanswered: u64,
    pub(super) arrivals: u64,
    pub(super) latencies_us: Vec<u32>,
    /// Obstacle points and tracks sent in the measured run's updates.
    pub(super) points: u64,
    pub(super) tracks: u64,
    /// Time spent sensing (scan and tracks) for the measured run's updates.
    pub(super) sensing: Duration,
}

/// A unicycle robot integrating the commands it is given.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Unicycle {
    /// Position x, metres.
    pub x: f64,
    /// Position y, metres.
    pub y: f64,
    /// Heading, radians.
    pub theta: f64,
    /// Forward speed being applied, m/s.
    pub v: f64,
    /// Yaw rate being applied, rad/s.
    pub w: f64,
}

impl Unicycle {
    /// Advances `dt_s` seconds along the arc of the current (v, w), exactly.
    pub fn advance(&mut self, dt_s: f64) {
        let (v, w) = (self.v, self.w);
        if w.abs() < 1e-9 {
            self.x += v * self.theta.cos() * dt_s;
            self.y += v * self.theta.sin() * dt_s;
        } else {
            let theta_end = self.theta + w * dt_s;
            self.x += v / w * (theta_end.sin() - self.theta.sin());
            self.y -= v / w * (theta_end.cos() - self.theta.cos());
            self.theta = crate::geom::normalize_angle(theta_end);
        }
    }
}

/// When the robots set off, and the measured run.
#[derive(Clone, Copy, Debug)]
pub(super) struct Run {
    pub(super) set_off: Instant,
    pub(super) start: Instant,
    pub(super) end: Instant,
}

/// Everything a session task needs.
#[derive(Clone, Debug)]
pub(super) struct Plan {
    pub(super) url: String,
    pub(super) token: Option<String>,
    pub(super) map: String,
    pub(super) start: Coordinates,
    pub(super) goal: Coordinates,
    pub(super) period: Duration,
    /// What the robots sense; `None` sends no obstacles.
    pub(super) sensors: Option<Arc<Sensors>>,
}

impl Plan {
    /// The heading from the start to the goal, radians: the robot's first heading.
    fn heading(&self) -> f64 {
        (self.goal.y - self.start.y).atan2(self.goal.x - self.start.x)
    }
}

type Ws = tokio_tungstenite::WebSocketStream<tokio_tungstenite::MaybeTlsStream<tokio::net::TcpStream>>;

/// A message as the service reads it.
fn text(message: &ClientMessage) -> Message {
    Message::text(serde_json::to_string(message).unwrap_or_default())
}

/// A goal on the wire, with no heading.
fn goal_at(at: Coordinates) -> GoalBody {
    GoalBody { x: at.x, y: at.y, theta: None }
}

/// The `start` of a session on `plan`'s map, from its start towards its goal.
fn start_message(plan: &Plan) -> ClientMessage {
    ClientMessage::Start(StartMessage {
        map_id: plan.map.clone(),
        pose: PoseBody { x: plan.start.x, y: plan.start.y, theta: plan.heading() },
        goal: goal_at(plan.goal),
        robot: None,
        planner: None,
        heading_tolerance: None,
        unknown_is_free: false,
        priority: None,
    })
}

/// Connects and sends `start`; `None` (with the outcome marked) when that fails.
async fn open(plan: &Plan, outcome: &mut SessionOutcome) -> Option<Ws> {
    let mut request = plan.url.as_str().into_client_request().ok()?;
    if let Some(token) = &plan.token {
        let value = format!("Bearer {token}").parse().ok()?;
        request.headers_mut().insert("authorization", value);
    }
    let connect = tokio_tungstenite::connect_async_with_config(
        request,
        // A small read buffer: tungstenite zero-fills all of it on every read.
        Some(tokio_tungstenite::tungstenite::protocol::WebSocketConfig::default().read_buffer_size(8 << 10)),
        true,
    );
    let Ok(Ok((mut ws, _))) = tokio::time::timeout(START_TIMEOUT, connect).await else {
        outcome.connect_error = true;
        return None;
    };
    if ws.send(text(&start_message(plan))).await.is_err() {
        outcome.connect_error = true;
        return None;
    }
    let answer = tokio::time::timeout(START_TIMEOUT, async {
        while let Some(Ok(message)) = ws.next().await {
            if let Message::Text(text) = message {
                return serde_json::from_str::<ServerMessage>(&text).ok();
            }
        }
        None
    })
    .await;
    match answer {
        Ok(Some(ServerMessage::Started { .. })) => {
            outcome.started = true;
            Some(ws)
        }
        Ok(Some(_)) => {
            outcome.start_error = true;
            None
        }
        _ => {
            outcome.connect_error = true;
            None
        }
    }
}

/// One robot: ramp up, then send updates at the rate until the end of the run.
pub(super) async fn session(
    plan: Plan,
    live: Arc<Live>,
    slots: Arc<tokio::sync::Semaphore>,
    ready: tokio::sync::mpsc::UnboundedSender<()>,
    mut go: tokio::sync::watch::Receiver<Option<Run>>,
    index: usize,
    offset: Duration,
) -> SessionOutcome {
    let mut outcome = SessionOutcome::default();
    let ws = {
        let _permit = slots.acquire().await;
        open(&plan, &mut outcome).await
    };
    let _ = ready.send(());
    drop(ready);
    let times = match go.wait_for(Option::is_some).await {
        Ok(times) => *times,
        Err(_) => None,
    };
    let Some(run) = times else {
        return outcome;
    };
    let Some(mut ws) = ws else {
        return outcome;
    };
    let mut driver = Driver::new(&plan, &live, run, index, &mut outcome);
    driver.drive(&mut ws, run.set_off + offset).await;
    let _ = tokio::time::timeout(Duration::from_secs(1), async {
        let _ = ws.send(text(&ClientMessage::Stop)).await;
        while let Some(Ok(_)) = ws.next().await {}
    })
    .await;
    outcome
}

/// What the drive loop does after a message from the server.
enum Next {
    /// Go on.
    Continue,
    /// Send this message.
    Send(ClientMessage),
}

/// The state of one robot's drive: its pose, the updates awaiting their `cmd`, and what
/// it has counted.
struct Driver<'a> {
    plan: &'a Plan,
    live: &'a Live,
    run: Run,
    /// The robot's index in the fleet.
    index: usize,
    outcome: &'a mut SessionOutcome,
    robot: Unicycle,
    heading_to_goal: bool,
    /// Each update sent, when, and whether it was sent in the measured run.
    pending: VecDeque<(u64, Instant, bool)>,
    seq: u64,
}

impl<'a> Driver<'a> {
    fn new(plan: &'a Plan, live: &'a Live, run: Run, index: usize, outcome: &'a mut SessionOutcome) -> Self {
        let robot = Unicycle { x: plan.start.x, y: plan.start.y, theta: plan.heading(), v: 0.0, w: 0.0 };
        Self {
            plan,
            live,
            run,
            index,
            outcome,
            robot,
            heading_to_goal: true,
            pending: VecDeque::new(),
            seq: 0,
        }
    }

    /// Pings until `first_tick` (the service closes idle sessions), then sends an update
    /// each period until the end of the run and waits for the last commands.
    async fn drive(&mut self, ws: &mut Ws, first_tick: Instant) {
        while first_tick.saturating_duration_since(Instant::now()) > KEEPALIVE {
            tokio::time::sleep(KEEPALIVE).await;
            if ws.send(Message::Ping(Default::default())).await.is_err() {
                self.outcome.closed_early = true;
                return;
            }
        }
        let mut ticker = tokio::time::interval_at(first_tick, self.plan.period);
        ticker.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
        let mut sending = true;
        let mut drain_until = self.run.end + DRAIN_TIMEOUT;
        while sending || !self.pending.is_empty() {
            let outgoing = tokio::select! {
                _ = ticker.tick(), if sending => {
                    if Instant::now() >= self.run.end {
                        sending = false;
                        drain_until = Instant::now() + DRAIN_TIMEOUT;
                        continue;
                    }
                    self.update()
                }
                () = tokio::time::sleep_until(drain_until), if !sending => break,
                message = ws.next() => match message {
                    Some(Ok(Message::Text(text))) => match self.on_text(&text) {
                        Next::Send(reply) if sending => reply,
                        _ => continue,
                    },
                    Some(Ok(Message::Close(_))) | None | Some(Err(_)) => {
                        self.outcome.closed_early = true;
                        break;
                    }
                    Some(Ok(_)) => continue,
                },
            };
            if ws.send(text(&outgoing)).await.is_err() {
                self.outcome.closed_early = true;
                break;
            }
        }
        self.outcome.unanswered += self.pending.iter().filter(|p| p.2).count() as u64;
    }

    /// The next update: the robot advanced one period, what it senses there, remembered
    /// until its `cmd`. The latency is timed from after sensing, when the update is sent.
    fn update(&mut self) -> ClientMessage {
        let dt_s = self.plan.period.as_secs_f64();
        self.robot.advance(dt_s);
        self.seq += 1;
        let robot = self.robot;
        let sensing = Instant::now();
        let measured = sensing >= self.run.start;
        let obstacles = match &self.plan.sensors {
            Some(sensors) => {
                let t_s = (sensing - self.run.set_off).as_secs_f64();
                sensors.observe(self.index, &crate::geom::Pose::new(robot.x, robot.y, robot.theta), t_s)
            }
            None => ObstaclesBody::default(),
        };
        let sent = Instant::now();
        if measured {
            self.outcome.updates += 1;
            self.outcome.points += obstacles.points.len() as u64;
            self.outcome.tracks += obstacles.tracks.len() as u64;
            self.outcome.sensing += sent - sensing;
        }
        self.pending.push_back((self.seq, sent, measured));
        ClientMessage::Update(UpdateMessage {
            seq: self.seq,
            pose: PoseBody { x: robot.x, y: robot.y, theta: robot.theta },
            velocity: VelocityBody { v: robot.v, w: robot.w },
            obstacles,
            dt: Some(dt_s),
        })
    }

    /// Counts one message from the server; on `arrived`, the `goal` that sends the robot
    /// back.
    fn on_text(&mut self, text: &str) -> Next {
        let received = Instant::now();
        let Ok(message) = serde_json::from_str::<ServerMessage>(text) else {
            self.outcome.errors += 1;
            return Next::Continue;
        };
        match message {
            ServerMessage::Cmd { seq, v, w, .. } => {
                self.on_cmd(seq, received);
                (self.robot.v, self.robot.w) = (v, w);
                Next::Continue
            }
            ServerMessage::Arrived { .. } => {
                self.outcome.arrivals += u64::from(Instant::now() >= self.run.start);
                self.heading_to_goal = !self.heading_to_goal;
                let target = if self.heading_to_goal { self.plan.goal } else { self.plan.start };
                Next::Send(ClientMessage::Goal(GoalMessage {
                    goal: Some(goal_at(target)),
                    x: None,
                    y: None,
                    theta: None,
                    pose: None,
                }))
            }
            ServerMessage::Error { seq, .. } => {
                self.outcome.errors += 1;
                self.live.errors.fetch_add(1, Ordering::Relaxed);
                if let Some(error_seq) = seq {
                    self.pending.retain(|&(s, _, _)| s != error_seq);
                }
                Next::Continue
            }
            ServerMessage::Started { .. } | ServerMessage::Path { .. } => Next::Continue,
        }
    }

    /// Matches a `cmd` to its update: earlier updates went unanswered; a measured one
    /// counts its latency.
    fn on_cmd(&mut self, cmd_seq: u64, received: Instant) {
        while let Some(&(_, _, measured)) = self.pending.front().filter(|p| p.0 < cmd_seq) {
            self.pending.pop_front();
            self.outcome.unanswered += u64::from(measured);
        }
        if let Some(&(s, sent, measured)) = self.pending.front() {
            if s == cmd_seq {
                self.pending.pop_front();
            }
            if s == cmd_seq && measured {
                let micros = (received - sent).as_micros().min(u128::from(u32::MAX)) as u32;
                self.outcome.latencies_us.push(micros);
                self.outcome.cmds += 1;
                self.live.cmds.fetch_add(1, Ordering::Relaxed);
            }
        }
    }
}
