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
            mode: output.mode(),
            local_goal: [output.local_goal.x, output.local_goal.y],
        });
        if output.mode() == Mode::Arrived && !active.arrived {
            replies.push(ServerMessage::Arrived { seq });
        }
        active.arrived = output.mode() == Mode::Arrived;
        replies
    }

    /// The controller replanned onto a changed map (keep-out zones) before the step of
    /// the last [`Effect::Step`]: the `path` (reason `map_changed`) to send before its
    /// replies. `None` before `start`.
    pub fn on_map_changed(&self, path: &[Point2]) -> Option<ServerMessage> {
        let active = self.active.as_ref()?;
        Some(ServerMessage::path(PathReason::MapChanged, path, &active.goal))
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::local::{Behaviour, VelocityCommand};
    use crate::map::CellState;

    const START: &str =
        r#"{"type": "start", "map_id": "m", "pose": {"x": 1, "y": 1}, "goal": {"x": 8, "y": 8}}"#;

    fn caps() -> UpdateCaps {
        UpdateCaps { max_points: 8, max_tracks: 2, max_track_id_bytes: 16 }
    }

    fn grid() -> OccupancyGrid {
        OccupancyGrid::try_new(10, 10, 1.0, Point2::origin(), vec![CellState::Free; 100]).unwrap()
    }

    fn update(seq: u64) -> String {
        format!(r#"{{"type": "update", "seq": {seq}, "pose": {{"x": 2, "y": 2}}}}"#)
    }

    /// A protocol after a successful `start` on a free 10 m x 10 m map.
    fn started() -> Protocol {
        let mut protocol = Protocol::new(0.1, caps());
        let Effect::Start(start) = protocol.on_text(START) else { panic!("start is not started") };
        let plan = protocol.check_start(start, &grid()).expect("a valid start");
        let reply = protocol.on_started(plan, "s1".into(), &[Point2::new(1.0, 1.0), Point2::new(8.0, 8.0)]);
        assert!(matches!(reply, ServerMessage::Started { ref session_id, .. } if session_id == "s1"));
        protocol
    }

    fn output(behaviour: Behaviour, v_mps: f64) -> StepOutput {
        StepOutput {
            command: VelocityCommand { v_mps, w_radps: 0.0 },
            behaviour,
            local_goal: Point2::new(3.0, 3.0),
            replanned: None,
            dwa: None,
            sensed: Default::default(),
        }
    }

    /// An error reply: its code, (the start of) its message, its seq.
    type Error<'a> = (ErrorCode, &'a str, Option<u64>);

    /// The error an effect replies with.
    fn error_of(effect: &Effect) -> Option<Error<'_>> {
        match effect {
            Effect::Reply(ServerMessage::Error { code, message, seq }) => {
                Some((*code, message.as_str(), *seq))
            }
            _ => None,
        }
    }

    /// Sends an update and finishes its step with `out`: the replies.
    fn step(protocol: &mut Protocol, seq: u64, out: &StepOutput) -> Vec<ServerMessage> {
        let effect = protocol.on_text(&update(seq));
        assert!(matches!(effect, Effect::Step { .. }), "update {seq}: {effect:?}");
        protocol.on_step(out)
    }

    #[test]
    fn messages_before_start_are_refused_or_read() {
        let cases: &[(&str, Option<Error>)] = &[
            ("{", Some((ErrorCode::MalformedJson, "not JSON", None))),
            ("[1]", Some((ErrorCode::InvalidMessage, "a message must be a JSON object", None))),
            (
                r#"{"type": "fly", "seq": 3}"#,
                Some((ErrorCode::InvalidMessage, "unknown message type `fly`", Some(3))),
            ),
            (&update(1), Some((ErrorCode::NotStarted, "send `start` first", Some(1)))),
            (
                r#"{"type": "goal", "x": 1, "y": 2}"#,
                Some((ErrorCode::NotStarted, "send `start` first", None)),
            ),
            (r#"{"type": "stop"}"#, None),
            (START, None),
        ];
        for (text, want) in cases {
            let mut protocol = Protocol::new(0.1, caps());
            let effect = protocol.on_text(text);
            match want {
                Some((code, start, seq)) => {
                    let (got, message, got_seq) =
                        error_of(&effect).unwrap_or_else(|| panic!("{text}: {effect:?}"));
                    assert_eq!((got, got_seq), (*code, *seq), "{text}");
                    assert!(message.starts_with(start), "{text}: {message}");
                }
                None => assert!(matches!(effect, Effect::Stop | Effect::Start(_)), "{text}: {effect:?}"),
            }
            assert!(!protocol.is_started());
        }
    }

    #[test]
    fn a_bad_start_names_its_field_and_a_second_start_is_refused() {
        let protocol = Protocol::new(0.1, caps());
        let cases = [
            (r#""robot": {"radius": 9}"#, ErrorCode::InvalidRobot, "radius"),
            (r#""heading_tolerance": 5"#, ErrorCode::InvalidMessage, "heading_tolerance"),
        ];
        for (extra, code, field) in cases {
            let text = START.replace(r#""map_id""#, &format!(r#"{extra}, "map_id""#));
            let mut fresh = Protocol::new(0.1, caps());
            let Effect::Start(start) = fresh.on_text(&text) else { panic!("{text}") };
            let Err(ServerMessage::Error { code: got, message, .. }) = protocol.check_start(start, &grid())
            else {
                panic!("{text} passed")
            };
            assert_eq!(got, code, "{text}");
            assert!(message.contains(field), "{text}: {message}");
        }
        let unknown = START.replace(r#""map_id""#, r#""robot": {"radiuss": 1}, "map_id""#);
        let effect = Protocol::new(0.1, caps()).on_text(&unknown);
        let (code, message, _) = error_of(&effect).unwrap();
        assert_eq!(code, ErrorCode::InvalidMessage);
        assert!(message.contains("at `robot.radiuss`: unknown field"), "{message}");
        let mut protocol = started();
        let effect = protocol.on_text(START);
        assert_eq!(error_of(&effect).map(|e| e.0), Some(ErrorCode::AlreadyStarted));
    }

    #[test]
    fn updates_must_come_in_order_with_fields_in_range() {
        let mut protocol = started();
        step(&mut protocol, 5, &output(Behaviour::Tracking, 0.2));
        let cases = [
            (update(5), ErrorCode::OutOfOrder, "seq 5 is not after the last one, 5"),
            (update(4), ErrorCode::OutOfOrder, "seq 4 is not after the last one, 5"),
            (
                r#"{"type": "update", "seq": 9, "pose": {"x": 99, "y": 2}}"#.into(),
                ErrorCode::InvalidMessage,
                "pose",
            ),
            (
                r#"{"type": "update", "seq": 9, "pose": {"x": 2, "y": 2}, "dt": -1}"#.into(),
                ErrorCode::InvalidMessage,
                "dt",
            ),
            (
                r#"{"type": "update", "seq": 9, "pose": {"x": 2, "y": 2}, "velocity": {"v": 1, "x": 0}}"#
                    .into(),
                ErrorCode::InvalidMessage,
                "velocity",
            ),
        ];
        for (text, code, contains) in cases {
            let effect = protocol.on_text(&text);
            let (got, message, _) = error_of(&effect).unwrap_or_else(|| panic!("{text}: {effect:?}"));
            assert_eq!(got, code, "{text}");
            assert!(message.contains(contains), "{text}: {message}");
        }
        // A refused update does not move the order on: 6 still follows 5.
        assert_eq!(step(&mut protocol, 6, &output(Behaviour::Tracking, 0.2)).len(), 1);
    }

    #[test]
    fn each_update_gets_one_cmd_clamped_and_arrived_is_sent_once_per_arrival() {
        let mut protocol = started();
        let too_fast = output(Behaviour::Tracking, 50.0);
        let replies = step(&mut protocol, 1, &too_fast);
        let [ServerMessage::Cmd { seq: 1, v, mode: Mode::Track, local_goal, .. }] = replies.as_slice() else {
            panic!("{replies:?}")
        };
        assert!(*v <= RobotLimits::default().max_speed_mps && *v > 0.0, "{v}");
        assert_eq!(*local_goal, [3.0, 3.0]);
        let arrivals: Vec<usize> = [
            (2, Behaviour::Arrived),
            (3, Behaviour::Arrived),
            (4, Behaviour::Tracking),
            (5, Behaviour::Arrived),
        ]
        .into_iter()
        .map(|(seq, behaviour)| {
            let replies = step(&mut protocol, seq, &output(behaviour, 0.0));
            assert!(matches!(replies[0], ServerMessage::Cmd { seq: s, .. } if s == seq));
            replies.iter().filter(|m| matches!(m, ServerMessage::Arrived { .. })).count()
        })
        .collect();
        assert_eq!(arrivals, [1, 0, 0, 1]);
        let replanned =
            StepOutput { replanned: Some(vec![Point2::new(2.0, 2.0), Point2::new(8.0, 8.0)]), ..too_fast };
        let replies = step(&mut protocol, 6, &replanned);
        assert!(matches!(replies[0], ServerMessage::Path { reason: PathReason::Replan, .. }), "{replies:?}");
        assert!(matches!(replies[1], ServerMessage::Cmd { seq: 6, .. }), "{replies:?}");
        // A step nobody asked for answers nothing.
        assert!(protocol.on_step(&output(Behaviour::Tracking, 0.0)).is_empty());
    }

    #[test]
    fn goals_are_checked_then_set_or_refused() {
        let mut protocol = started();
        let cases = [
            (r#"{"type": "goal", "x": 1}"#, Some("a goal needs x and y")),
            (r#"{"type": "goal", "goal": {"x": 1, "y": 2, "theta": 1e999}}"#, Some("not JSON")),
            (r#"{"type": "goal", "goal": {"x": 1, "y": 2}}"#, None),
            (r#"{"type": "goal", "x": 1, "y": 2, "theta": 0.5}"#, None),
        ];
        for (text, refused) in cases {
            let effect = protocol.on_text(text);
            match refused {
                Some(start) => {
                    let (_, message, seq) = error_of(&effect).unwrap_or_else(|| panic!("{text}: {effect:?}"));
                    assert!(message.starts_with(start) && seq.is_none(), "{text}: {message}");
                }
                None => {
                    let Effect::SetGoal { from, goal } = effect else { panic!("{text}: {effect:?}") };
                    assert_eq!((from.position().x, goal.x, goal.y), (1.0, 1.0, 2.0), "{text}");
                    let path = [Point2::new(1.0, 1.0), Point2::new(1.0, 2.0)];
                    let reply = protocol.on_goal_set(Ok(&path));
                    assert!(
                        matches!(reply, Some(ServerMessage::Path { reason: PathReason::Goal, .. })),
                        "{reply:?}"
                    );
                }
            }
        }
        let Effect::SetGoal { .. } = protocol.on_text(r#"{"type": "goal", "x": 9, "y": 9}"#) else {
            panic!()
        };
        let reply = protocol.on_goal_set(Err(&PlanError::NoPath));
        assert!(
            matches!(reply, Some(ServerMessage::Error { code: ErrorCode::NoPath, seq: None, .. })),
            "{reply:?}"
        );
        assert!(protocol.on_goal_set(Ok(&[])).is_none());
    }
}
