//! One control step: begin, replan check, behaviours and recovery, the DWA.

use std::ops::ControlFlow;

use super::*;
use crate::geom::{Point2, Real, Vector2, normalize_angle};
use crate::local::dwa::{DwaQuery, DynamicWindow, MovingObstacle, ObstacleField, PointIndex};
use crate::local::{Behaviour, DwaSummary, Mode, Observation, Step, StepOutput};

/// What the start of a step leaves for the rest of it.
#[derive(Debug)]
pub(super) struct Begun {
    /// The clamped control period, seconds.
    pub(super) dt_s: Real,
    /// The dynamic window of this period.
    pub(super) window: DynamicWindow,
    /// Distance to the goal, metres.
    pub(super) to_goal_m: Real,
}

/// What the behaviours and recovery leave for the DWA.
#[derive(Debug)]
pub(super) struct Control {
    pub(super) points: PointIndex,
    pub(super) local_goal: Point2,
    pub(super) decision: Decision,
    pub(super) replanned: Option<Vec<Point2>>,
}

/// Where a step waits for the plan it asked for ([`Step::Plan`]), until
/// [`Controller::resume`].
#[derive(Debug)]
pub(super) enum Pending {
    /// At the replan check before the control step (sensed points block the path ahead, or
    /// the robot is off the path).
    Replan(Begun),
    /// At the replan that ends a recovery (boxed: rare, and the largest).
    RecoveryReplan(Begun, Box<Control>),
}

impl Navigator {
    /// The start of a step: the clock, the tracks, the progress along the path, and the
    /// steps that end there (`Break`: failed, at the goal).
    pub(super) fn begin_step(&mut self, observation: &Observation) -> ControlFlow<StepOutput, Begun> {
        let p = self.config.dwa;
        let robot = self.config.robot;
        let dt = if observation.dt_s.is_finite() {
            observation.dt_s.clamp(p.min_control_period_s, p.max_control_period_s)
        } else {
            p.min_control_period_s
        };
        self.time_s += dt;
        let pose = observation.pose;
        let here = pose.position();
        let window = DynamicWindow::new(&robot, observation.velocity, dt);
        self.update_tracks(&observation.tracks, &observation.peers);
        if self.behaviour.mode() == Mode::Failed {
            return ControlFlow::Break(self.output(
                window.brake(),
                Behaviour::Failed,
                self.goal.position,
                None,
            ));
        }

        // Progress along the path (a window around the last projection, so loops in the
        // path do not make the projection jump).
        self.robot_s = self.path.project(here, self.robot_s - 1.0, self.robot_s + 3.0).0;

        // Arrival.
        let goal = self.goal.position;
        let to_goal = (goal - here).norm();
        if to_goal <= self.config.arrival_tolerance_m {
            let heading_err = match (self.goal.theta, self.config.arrival_heading_tolerance_rad) {
                (Some(theta), Some(tol)) => {
                    Some(normalize_angle(theta - pose.theta)).filter(|e| e.abs() > tol)
                }
                _ => None,
            };
            let command = match heading_err {
                None => window.brake(),
                Some(err) => turn_on_the_spot(err, &window, &robot),
            };
            let stopped = command.v_mps.abs() < 1e-9 && command.w_radps.abs() < 1e-9;
            let behaviour =
                if heading_err.is_none() && stopped { Behaviour::Arrived } else { Behaviour::Arriving };
            return ControlFlow::Break(self.output(command, behaviour, goal, None));
        }
        if self.behaviour.mode() == Mode::Arrived {
            self.report(Behaviour::Tracking);
        }
        ControlFlow::Continue(Begun { dt_s: dt, window, to_goal_m: to_goal })
    }

    /// The step after the first replan check (`replanned`: what that replan found): local
    /// goal, behaviours, stuck detection and recovery, the turn onto a new path, then the
    /// DWA, unless a recovery ends with a replan due (then the step asks for it and waits,
    /// [`Pending::RecoveryReplan`]).
    pub(super) fn step_after_replan_check(
        &mut self,
        observation: &Observation,
        begun: Begun,
        replanned: Option<Vec<Point2>>,
    ) -> Step {
        let pose = observation.pose;
        let here = pose.position();
        if replanned.is_some() {
            self.robot_s = self.path.project(here, 0.0, 3.0).0;
        }
        let points = self.point_index(observation);
        self.predict_tracks();
        let decision = if self.config.behaviours.enabled {
            self.decide(pose, observation.velocity.v_mps, &points)
        } else {
            Decision::track()
        };
        // After `decide`, which starts and ends the ways back after a pass.
        let local_goal = decision.local_goal.unwrap_or_else(|| self.visible_lookahead(here, &points));
        self.update_window();
        self.note_progress(decision.mode());
        let crowded = self.crowded(here);
        let control = Control { points, local_goal, decision, replanned };
        match self.recovery_stage(observation, begun, crowded, control) {
            ControlFlow::Continue((begun, control)) => {
                self.alignment_stage(observation, begun, crowded, control)
            }
            ControlFlow::Break(step) => step,
        }
    }

    /// The sensed points the map and the tracks do not explain, indexed for the DWA and
    /// the behaviours' room checks.
    ///
    /// A point on a cell the map blocks (a scan's hit on a known wall, most of a real
    /// scan) is left out: every check that reads the index reads the same map too, and the
    /// point is no nearer to any pose than that cell's square, which the map's checks weigh
    /// exactly near contact. A point within the disc (plus `track_point_margin_m`) of a
    /// track seen in this observation, or of a peer, is that robot or walker, which the DWA
    /// already weighs where it will be: as a static point it would also hold the robot off
    /// where it is now (so no following), and it is what the replans leave out too
    /// ([`Self::novel_points`]). Both only cost time otherwise (a 180-beam scan of known
    /// walls made a step four times dearer).
    fn point_index(&self, observation: &Observation) -> PointIndex {
        let p = self.config.dwa;
        let robot = self.config.robot;
        let grid = self.map.grid();
        let unknown = self.config.unknown_is_free;
        let margin = self.config.replan.track_point_margin_m;
        let bodies: Vec<(Point2, Real)> = self
            .tracks
            .values()
            .filter(|t| t.peer.is_some() || t.last_seen_s >= self.time_s)
            .map(|t| (t.position, t.radius_m + margin))
            .collect();
        let unexplained: Vec<Point2> = observation
            .points
            .iter()
            .copied()
            .filter(|q| !grid.on_blocked_cell(*q, unknown) && bodies.iter().all(|(c, r)| (q - c).norm() > *r))
            .collect();
        PointIndex::new(
            &unexplained,
            observation.pose.position(),
            p.reach_m(&robot),
            p.clearance_cap_m,
            p.point_grid_resolution_m,
            robot.radius_m + p.static_margin_m,
        )
    }

    /// Moving obstacles: predicted at constant estimated velocity (both controllers: the
    /// prediction is the DWA's obstacle model, not a behaviour).
    fn predict_tracks(&mut self) {
        let min_speed = self.config.behaviours.min_track_speed_mps;
        self.moving.clear();
        for t in self.tracks.values() {
            let velocity = if t.velocity.norm() >= min_speed { t.velocity } else { Vector2::zeros() };
            let yaw_rate_radps = if velocity.norm() > 0.0 { t.yaw_rate_radps } else { 0.0 };
            self.moving.push(MovingObstacle {
                position: t.position,
                velocity,
                radius_m: t.radius_m,
                yaw_rate_radps,
            });
        }
    }

    /// Stuck detection: progress along the path (or waiting, or following) restarts the
    /// stuck timer; real progress forgets the recoveries.
    fn note_progress(&mut self, mode: Mode) {
        let r = self.config.recovery;
        if self.robot_s > self.progress_s + r.stuck_progress_m || matches!(mode, Mode::Wait | Mode::Follow) {
            if self.robot_s > self.progress_s + r.recovered_progress_m {
                self.recoveries = 0;
            }
            self.progress_s = self.progress_s.max(self.robot_s);
            self.progress_time_s = self.time_s;
        }
    }

    /// Whether a moving obstacle is within d + the engage margin of the robot at `here`:
    /// then no recovery (it turns and backs up blind to them) and no turn on the spot.
    fn crowded(&self, here: Point2) -> bool {
        let b = self.config.behaviours;
        let robot = self.config.robot;
        self.tracks.values().any(|t| {
            t.velocity.norm() >= b.min_track_speed_mps
                && (t.position - here).norm() - t.radius_m - robot.radius_m
                    < b.safety_distance_m + b.engage_margin_m
        })
    }

    /// Recovery: one starts after a stuck window (or the navigator fails after too many),
    /// runs its phases, and ends with a replan. `Break` is the step when recovery decides it;
    /// `Continue` hands the step on.
    fn recovery_stage(
        &mut self,
        observation: &Observation,
        begun: Begun,
        crowded: bool,
        control: Control,
    ) -> ControlFlow<Step, (Begun, Control)> {
        let r = self.config.recovery;
        let Control { local_goal, .. } = control;
        // Recovery turns and backs up blind to moving obstacles: not with one close by.
        if crowded {
            self.behaviour.recovery = None;
        }
        if r.enabled
            && !crowded
            && self.behaviour.recovery.is_none()
            && self.time_s - self.progress_time_s > r.stuck_window_s
        {
            self.recoveries += 1;
            if self.recoveries > r.max_recoveries {
                return ControlFlow::Break(Step::Command(self.output(
                    begun.window.brake(),
                    Behaviour::Failed,
                    local_goal,
                    control.replanned,
                )));
            }
            self.behaviour.recovery = Some(RecoveryPhase::Rotate { until_s: self.time_s + r.rotate_s });
            self.progress_time_s = self.time_s;
        }
        if self.behaviour.recovery.is_some() {
            if let Some((command, phase)) =
                self.recover(observation, &begun.window, local_goal, &control.points)
            {
                return ControlFlow::Break(Step::Command(self.output(
                    command,
                    Behaviour::Recovering { phase },
                    local_goal,
                    control.replanned,
                )));
            }
            // Recovery over: replan from here, around what has been seen.
            if self.replan_due(observation, true) {
                self.pending = Some(Pending::RecoveryReplan(begun, Box::new(control)));
                return ControlFlow::Break(Step::Plan(self.replan_request(observation)));
            }
            self.progress_time_s = self.time_s;
        }
        ControlFlow::Continue((begun, control))
    }

    /// Turning on the spot towards a new path, unless a behaviour or a moving obstacle
    /// close by needs the DWA; else the DWA ([`Self::control`]).
    fn alignment_stage(
        &mut self,
        observation: &Observation,
        begun: Begun,
        crowded: bool,
        control: Control,
    ) -> Step {
        let pose = observation.pose;
        if let Some(since_s) = self.behaviour.aligning_since_s {
            let err = bearing_error(pose, control.local_goal);
            if err.abs() < ALIGNED_RAD
                || crowded
                || control.decision.mode() != Mode::Track
                || self.behaviour.recovery.is_some()
            {
                self.behaviour.aligning_since_s = None;
            } else {
                // Turning counts as progress, but only for a stuck window: a robot that
                // cannot turn (held, or its heading misreported) is stuck like any other.
                if self.time_s - since_s < self.config.recovery.stuck_window_s {
                    self.progress_time_s = self.time_s;
                }
                let command = turn_on_the_spot(err, &begun.window, &self.config.robot);
                return Step::Command(self.output(
                    command,
                    Behaviour::Aligning,
                    control.local_goal,
                    control.replanned,
                ));
            }
        }
        Step::Command(self.control(observation, begun, control))
    }

    /// The end of a step: the goal's speed cap and the DWA.
    pub(super) fn control(
        &mut self,
        observation: &Observation,
        begun: Begun,
        control: Control,
    ) -> StepOutput {
        let p = self.config.dwa;
        let robot = self.config.robot;
        let behaviours = self.config.behaviours;
        let pose = observation.pose;
        let here = pose.position();
        let Control { points, local_goal, mut decision, replanned } = control;
        let window = begun.window;
        // Slow down for the goal so the robot can stop on it.
        let goal_cap =
            (2.0 * robot.max_brake_mps2 * (begun.to_goal_m - 0.5 * self.config.arrival_tolerance_m).max(0.0))
                .sqrt();
        if goal_cap < robot.max_speed_mps {
            decision.speed_cap_mps = Some(decision.speed_cap_mps.map_or(goal_cap, |c| c.min(goal_cap)));
        }
        let dynamic_gap_m = if behaviours.enabled || behaviours.classic_keeps_d {
            behaviours.safety_distance_m
        } else {
            p.static_margin_m
        };
        let query = DwaQuery {
            pose,
            velocity: observation.velocity,
            dt_s: begun.dt_s,
            local_goal,
            path: &self.window,
            speed_cap_mps: decision.speed_cap_mps,
            dynamic_gap_m,
            path_weight_scale: decision.path_weight_scale,
        };
        let field = ObstacleField {
            map: Some(self.map.local_clearance(self.config.unknown_is_free)),
            exact: Some(self.map.square_distance(self.config.unknown_is_free)),
            points: &points,
            moving: &self.moving,
        };
        let choice = self.dwa.plan(&query, &field);
        self.dwa_summary = Some(DwaSummary::from(&choice));
        if let Choice::Evading { reversed, .. } = &mut self.behaviour.chosen {
            *reversed = choice.command.v_mps < 0.0;
        }
        // Waiting is standing still: brake straight, no turning on the spot (the track was
        // judged not to come within d of where the robot stops), or first backing off
        // straight when that is what keeps d (`Navigator::back_off_s`).
        let (command, standing) = match decision.step_aside() {
            Some(target) => {
                let arrived_m = self.config.behaviours.step_aside_arrived_m;
                step_aside_command(pose, target, arrived_m, &window, &robot)
            }
            None if decision.mode() == Mode::Wait && decision.back_off => {
                (reverse_straight(&window, &robot), false)
            }
            // Giving way with nowhere to step aside: back off while there is room behind.
            None if decision.back_off && self.room_behind(pose, &points) => {
                (reverse_straight(&window, &robot), false)
            }
            None if decision.back_off => (window.brake(), false),
            None if decision.mode() == Mode::Wait => (window.brake(), false),
            None => (choice.command, false),
        };
        let (_, off_path_m) = self.path.project(here, self.robot_s - 1.0, self.robot_s + 1.0);
        let near = choice.static_gap_m.min(choice.dynamic_gap_m)
            < behaviours.near_clearance_fraction * p.clearance_cap_m;
        let returning = self.behaviour.way_back.is_some();
        let after = AfterDwa { off_path_m, near, standing, returning };
        let behaviour = reported(&decision.choice, &after, &behaviours);
        self.output(command, behaviour, local_goal, replanned)
    }
}
