//! One control step: begin, replan check, behaviours and recovery, the DWA.

use super::*;
use crate::geom::{Point2, Real, Vector2, normalize_angle};
use crate::local::dwa::{DwaQuery, DynamicWindow, MovingObstacle, ObstacleField, PointIndex};
use crate::local::{DwaSummary, Mode, Observation, Step, StepOutput, VelocityCommand};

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
    /// steps that end there (failed, at the goal).
    pub(super) fn begin_step(&mut self, observation: &Observation) -> Result<Begun, StepOutput> {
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
        self.update_tracks(&observation.tracks);
        if self.mode == Mode::Failed {
            return Err(self.output(window.brake(), Mode::Failed, self.goal.position, None));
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
            let mode = if heading_err.is_none() && stopped { Mode::Arrived } else { Mode::Track };
            return Err(self.output(command, mode, goal, None));
        }
        if self.mode == Mode::Arrived {
            self.set_mode(Mode::Track);
        }
        Ok(Begun { dt_s: dt, window, to_goal_m: to_goal })
    }

    /// The step after the first replan check (`replanned`: what that replan found): local
    /// goal, behaviours, stuck detection and recovery, then the DWA, unless a recovery
    /// ends with a replan due (then the step asks for it and waits, [`Pending::RecoveryReplan`]).
    pub(super) fn step_after_replan_check(
        &mut self,
        observation: &Observation,
        begun: Begun,
        replanned: Option<Vec<Point2>>,
    ) -> Step {
        let p = self.config.dwa;
        let robot = self.config.robot;
        let pose = observation.pose;
        let here = pose.position();
        if replanned.is_some() {
            self.robot_s = self.path.project(here, 0.0, 3.0).0;
        }
        let reach = p.reach_m(&robot);
        let points = PointIndex::new(
            &observation.points,
            here,
            reach,
            p.clearance_cap_m,
            p.point_grid_resolution_m,
            robot.radius_m + p.static_margin_m,
        );

        // Moving obstacles: predicted at constant estimated velocity (both controllers: the
        // prediction is the DWA's obstacle model, not a behaviour).
        let behaviours = self.config.behaviours;
        self.moving.clear();
        for t in self.tracks.values() {
            let velocity = if t.velocity.norm() >= behaviours.min_track_speed_mps {
                t.velocity
            } else {
                Vector2::zeros()
            };
            self.moving.push(MovingObstacle { position: t.position, velocity, radius_m: t.radius_m });
        }

        let decision = if behaviours.enabled {
            self.decide(pose, observation.velocity.v_mps, &points)
        } else {
            Decision {
                mode: Mode::Track,
                speed_cap_mps: None,
                path_weight_scale: 1.0,
                local_goal: None,
                back_off: false,
                step_aside: None,
            }
        };
        // After `decide`, which starts and ends the ways back after a pass.
        let local_goal = decision.local_goal.unwrap_or_else(|| self.visible_lookahead(here, &points));
        self.update_window();

        // Stuck detection: no progress along the path for a while outside wait/follow.
        let r = self.config.recovery;
        if self.robot_s > self.progress_s + r.stuck_progress_m
            || matches!(decision.mode, Mode::Wait | Mode::Follow)
        {
            if self.robot_s > self.progress_s + 1.0 {
                self.recoveries = 0;
            }
            self.progress_s = self.progress_s.max(self.robot_s);
            self.progress_time_s = self.time_s;
        }
        // Recovery turns and backs up blind to moving obstacles: not with one close by.
        let crowded = self.tracks.values().any(|t| {
            t.velocity.norm() >= behaviours.min_track_speed_mps
                && (t.position - here).norm() - t.radius_m - robot.radius_m
                    < behaviours.safety_distance_m + behaviours.engage_margin_m
        });
        if crowded {
            self.recovery = None;
        }
        if r.enabled
            && !crowded
            && self.recovery.is_none()
            && self.time_s - self.progress_time_s > r.stuck_window_s
        {
            self.recoveries += 1;
            if self.recoveries > r.max_recoveries {
                return Step::Command(self.output(begun.window.brake(), Mode::Failed, local_goal, replanned));
            }
            self.recovery = Some(RecoveryPhase::Rotate { until_s: self.time_s + r.rotate_s });
            self.progress_time_s = self.time_s;
        }
        if self.recovery.is_some() {
            if let Some(command) = self.recover(observation, &begun.window, local_goal, &points) {
                return Step::Command(self.output(command, Mode::Recover, local_goal, replanned));
            }
            // Recovery over: replan from here, around what has been seen.
            if self.replan_due(observation, true) {
                let control = Control { points, local_goal, decision, replanned };
                self.pending = Some(Pending::RecoveryReplan(begun, Box::new(control)));
                return Step::Plan(self.replan_request(here));
            }
            self.progress_time_s = self.time_s;
        }
        // Turning on the spot towards a new path, unless a behaviour or a moving obstacle
        // close by needs the DWA.
        if self.aligning {
            let err = bearing_error(pose, local_goal);
            if err.abs() < ALIGNED_RAD || crowded || decision.mode != Mode::Track || self.recovery.is_some() {
                self.aligning = false;
            } else {
                // Turning counts as progress, but only for a stuck window: a robot that
                // cannot turn (held, or its heading misreported) is stuck like any other.
                if self.time_s - self.aligning_since_s < self.config.recovery.stuck_window_s {
                    self.progress_time_s = self.time_s;
                }
                let command = turn_on_the_spot(err, &begun.window, &robot);
                return Step::Command(self.output(command, Mode::Track, local_goal, replanned));
            }
        }
        let control = Control { points, local_goal, decision, replanned };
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
        self.evade_reversed = decision.local_goal.is_some() && choice.command.v_mps < 0.0;
        let mut mode = decision.mode;
        if mode == Mode::Track {
            let (_, off_path) = self.path.project(here, self.robot_s - 1.0, self.robot_s + 1.0);
            let near = choice.static_gap_m.min(choice.dynamic_gap_m) < 0.5 * p.clearance_cap_m;
            if off_path > 0.3 || (near && off_path > 0.1) {
                mode = Mode::Avoid;
            }
        }
        // Waiting is standing still: brake straight, no turning on the spot (the track was
        // judged not to come within d of where the robot stops), or first backing off
        // straight when that is what keeps d (`Navigator::back_off_s`).
        let command = match mode {
            _ if decision.step_aside.is_some() => {
                let target = decision.step_aside.unwrap_or(here);
                let (command, standing) = step_aside_command(pose, target, &window, &robot);
                mode = if standing { Mode::Wait } else { Mode::Evade };
                command
            }
            Mode::Wait if decision.back_off => VelocityCommand {
                v_mps: robot.min_speed_mps.clamp(window.v_min_mps, window.v_max_mps),
                w_radps: 0.0f64.clamp(window.w_min_radps, window.w_max_radps),
            },
            Mode::Wait => window.brake(),
            _ => choice.command,
        };
        self.output(command, mode, local_goal, replanned)
    }
}
