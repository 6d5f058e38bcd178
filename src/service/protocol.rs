//! The session protocol as a pure state machine: no async, no I/O, no store, no clock.
//!
//! [`Protocol`] holds what the protocol remembers between messages (whether the session
//! has started, the last `seq`, the last pose, whether `arrived` was sent, the goal) and
//! decides every reply. [`Protocol::on_text`] reads one client message and answers with an
//! [`Effect`]: a reply, or work for the shell (`service::ws`: look a map up, build a
//! controller, step it, set its goal); the shell reports the work's result back
//! ([`Protocol::check_start`], [`Protocol::on_started`], [`Protocol::on_step`],
//! [`Protocol::on_goal_set`]) and sends the messages they return. The socket, the
//! registry, the metrics and the blocking pool stay in the shell.

use super::validate::{UpdateCaps, UpdateRules, clamp_velocity, observation};
use crate::geom::{Point2, Pose};
use crate::local::{Mode, Observation, RobotLimits, StepOutput};
use crate::map::OccupancyGrid;
use crate::plan::PlanError;
use crate::wire::ws::{goal_theta_error, heading_tolerance};
use crate::wire::{
    ClientMessage, ErrorCode, GoalBody, GoalMessage, PathPoints, PathReason, PoseBody, ServerMessage,
    StartMessage, UpdateMessage,
};

/// What the shell does after a client message.
#[derive(Debug)]
pub enum Effect {
    /// Send this message; the session goes on.
    Reply(ServerMessage),
    /// Look up the `start`'s map (missing: reply [`Protocol::map_not_found`]), then check
    /// the rest with [`Protocol::check_start`].
    Start(StartMessage),
    /// Step the controller with this observation and report with [`Protocol::on_step`].
    Step {
        /// The validated observation.
        observation: Observation,
        /// The pose the update reported, for the registry.
        pose: PoseBody,
    },
    /// Set the controller's goal, replanning from `from`, and report with
    /// [`Protocol::on_goal_set`].
    SetGoal {
        /// Where to plan from: the message's pose, or the last reported one.
        from: Pose,
        /// The new goal.
        goal: GoalBody,
    },
    /// The client sent `stop`: close the session normally.
    Stop,
}

/// A `start` whose fields are valid on its map: what the controller is built from.
#[derive(Clone, Debug)]
pub struct StartPlan {
    /// The message.
    pub start: StartMessage,
    /// The robot's limits: the defaults with the message's over them.
    pub robot: RobotLimits,
    /// How close the heading must come to the goal's before arrival, radians.
    pub heading_tolerance_rad: f64,
    /// The plausibility rules of this session's updates.
    rules: UpdateRules,
}

/// An open session's state.
#[derive(Debug)]
struct Active {
    rules: UpdateRules,
    last_seq: Option<u64>,
    last_pose: Pose,
    arrived: bool,
    /// The current goal (its `theta` gives the paths' last heading).
    goal: GoalBody,
}

/// The work handed to the shell and not yet reported.
#[derive(Debug, Default)]
enum InFlight {
    #[default]
    None,
    /// An update's step: its `seq` and pose.
    Step(u64, PoseBody),
    /// A goal being set.
    Goal(GoalBody),
}

/// The protocol of one session (see the module's header).
#[derive(Debug)]
pub struct Protocol {
    default_dt_s: f64,
    caps: UpdateCaps,
    active: Option<Active>,
    in_flight: InFlight,
}

impl Protocol {
    /// A session not yet started: updates without `dt` last `default_dt_s` seconds and
    /// may carry at most `caps`.
    pub fn new(default_dt_s: f64, caps: UpdateCaps) -> Self {
        Self { default_dt_s, caps, active: None, in_flight: InFlight::None }
    }

    /// Whether `start` has succeeded.
    pub fn is_started(&self) -> bool {
        self.active.is_some()
    }

    /// Reads one text message: malformed JSON and messages that are not the protocol's
    /// are answered here (naming what is wrong); the rest go to [`Self::on_message`].
    pub fn on_text(&mut self, text: &str) -> Effect {
        let value: serde_json::Value = match serde_json::from_str(text) {
            Ok(value) => value,
            Err(e) => return reply(ErrorCode::MalformedJson, format!("not JSON: {e}"), None),
        };
        let seq = value.get("seq").and_then(|s| s.as_u64());
        match ClientMessage::from_value(value) {
            Ok(message) => self.on_message(message),
            Err(e) => reply(ErrorCode::InvalidMessage, e, seq),
        }
    }

    /// One client message: its checks that need no store, and what to do next.
    pub fn on_message(&mut self, message: ClientMessage) -> Effect {
        match message {
            ClientMessage::Start(_) if self.active.is_some() => {
                reply(ErrorCode::AlreadyStarted, "the session has already started", None)
            }
            ClientMessage::Start(start) => Effect::Start(start),
            ClientMessage::Update(update) => self.update(update),
            ClientMessage::Goal(goal) => self.goal(goal),
            ClientMessage::Stop => Effect::Stop,
        }
    }

    /// The reply to a `start` whose map does not exist.
    pub fn map_not_found(map_id: &str) -> ServerMessage {
        ServerMessage::error(ErrorCode::MapNotFound, format!("no map with id `{map_id}`"), None)
    }

    /// Checks a `start` against its map's `grid`: the robot's limits, the heading
    /// tolerance and the goal's heading, in that order.
    pub fn check_start(&self, start: StartMessage, grid: &OccupancyGrid) -> Result<StartPlan, ServerMessage> {
        let error = |code, message: String| ServerMessage::error(code, message, None);
        let robot = start
            .robot
            .unwrap_or_default()
            .apply(RobotLimits::default())
            .map_err(|m| error(ErrorCode::InvalidRobot, m))?;
        let heading_tolerance_rad =
            heading_tolerance(start.heading_tolerance).map_err(|m| error(ErrorCode::InvalidMessage, m))?;
        if let Some(message) = goal_theta_error(&start.goal) {
            return Err(error(ErrorCode::InvalidMessage, message));
        }
        let rules = UpdateRules::new(grid, robot, self.default_dt_s, self.caps);
        Ok(StartPlan { start, robot, heading_tolerance_rad, rules })
    }

    /// The session started as `id` with its first global `path`: the `started` reply.
    pub fn on_started(&mut self, plan: StartPlan, id: String, path: &[Point2]) -> ServerMessage {
        let StartPlan { start, rules, .. } = plan;
        let path = PathPoints::new(path, &start.goal);
        self.active = Some(Active {
            rules,
            last_seq: None,
            last_pose: start.pose.into(),
            arrived: false,
            goal: start.goal,
        });
        ServerMessage::Started { session_id: id, path }
    }

    /// An `update`: in order after `start`, every field in range.
    fn update(&mut self, update: UpdateMessage) -> Effect {
        let seq = update.seq;
        let Some(active) = self.active.as_ref() else {
            return reply(ErrorCode::NotStarted, "send `start` first", Some(seq));
        };
        if let Some(last) = active.last_seq
            && seq <= last
        {
            return reply(
                ErrorCode::OutOfOrder,
                format!("seq {seq} is not after the last one, {last}"),
                Some(seq),
            );
        }
        match observation(&update, &active.rules) {
            Ok(observation) => {
                self.in_flight = InFlight::Step(seq, update.pose);
                Effect::Step { observation, pose: update.pose }
            }
            Err(message) => reply(ErrorCode::InvalidMessage, message, Some(seq)),
        }
    }

    /// The step of the last [`Effect::Step`] is done: the replies to its update (a `path`
    /// when it replanned, the `cmd` clamped into the robot's limits, `arrived` the first
    /// time it arrives). Empty when no step was asked for.
    pub fn on_step(&mut self, output: &StepOutput) -> Vec<ServerMessage> {
        let (Some(active), InFlight::Step(seq, pose)) =
            (self.active.as_mut(), std::mem::take(&mut self.in_flight))
        else {
            return Vec::new();
        };
        active.last_seq = Some(seq);
        active.last_pose = pose.into();
        let mut replies = Vec::with_capacity(3);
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
            mode: output.mode,
            local_goal: [output.local_goal.x, output.local_goal.y],
        });
        if output.mode == Mode::Arrived && !active.arrived {
            replies.push(ServerMessage::Arrived { seq });
        }
        active.arrived = output.mode == Mode::Arrived;
        replies
    }

    /// The step of the last [`Effect::Step`] failed (the session ends): the update's `seq`.
    pub fn on_step_failed(&mut self) -> Option<u64> {
        match std::mem::take(&mut self.in_flight) {
            InFlight::Step(seq, _) => Some(seq),
            _ => None,
        }
    }

    /// A `goal`: after `start`, with finite coordinates and heading.
    fn goal(&mut self, message: GoalMessage) -> Effect {
        let Some(active) = self.active.as_ref() else {
            return reply(ErrorCode::NotStarted, "send `start` first", None);
        };
        let Some(goal) = message.goal() else {
            return reply(ErrorCode::InvalidMessage, "a goal needs x and y", None);
        };
        if !(goal.x.is_finite() && goal.y.is_finite()) {
            return reply(ErrorCode::InvalidMessage, "goal must be finite", None);
        }
        if let Some(message) = goal_theta_error(&goal) {
            return reply(ErrorCode::InvalidMessage, message, None);
        }
        let from = message.pose.map(Pose::from).unwrap_or(active.last_pose);
        self.in_flight = InFlight::Goal(goal);
        Effect::SetGoal { from, goal }
    }

    /// The goal of the last [`Effect::SetGoal`] was set (its new global path) or refused
    /// (the planner's error; the old goal stays): the reply. `None` when no goal was asked for.
    pub fn on_goal_set(&mut self, result: Result<&[Point2], &PlanError>) -> Option<ServerMessage> {
        let (Some(active), InFlight::Goal(goal)) =
            (self.active.as_mut(), std::mem::take(&mut self.in_flight))
        else {
            return None;
        };
        Some(match result {
            Ok(path) => {
                active.arrived = false;
                active.goal = goal;
                ServerMessage::path(PathReason::Goal, path, &goal)
            }
            Err(error) => ServerMessage::error(ErrorCode::from(error), error.to_string(), None),
        })
    }
}

/// An [`Effect::Reply`] with an error.
fn reply(code: ErrorCode, message: impl Into<String>, seq: Option<u64>) -> Effect {
    Effect::Reply(ServerMessage::error(code, message, seq))
}
