//! A stand-in controller (pure pursuit on the global plan) used until the DWA navigator of
//! [`crate::local`] is wired in. It plans with [`crate::plan::plan`] and steers to a point
//! a fixed distance ahead on the smoothed path.

use std::sync::Arc;

use crate::geom::{Point2, Pose, Real, normalize_angle};
use crate::local::{Controller, Goal, Mode, Observation, RobotLimits, StepOutput, VelocityCommand};
use crate::plan::{PlanError, PlanLimits, PlanRequest, PlannerKind, PlanningMap, plan};

use super::session::SessionController;

/// Pure pursuit over the smoothed global path.
#[derive(Debug)]
pub struct PathFollower {
    map: Arc<PlanningMap>,
    robot: RobotLimits,
    planner: PlannerKind,
    limits: PlanLimits,
    goal: Goal,
    path: Vec<Point2>,
    next: usize,
    failed: bool,
}

/// Distance within which the goal counts as reached, metres.
const GOAL_TOLERANCE_M: Real = 0.1;
/// Look-ahead distance, metres.
const LOOKAHEAD_M: Real = 0.3;

impl PathFollower {
    /// Plans from `start` to `goal` and returns a follower of that path.
    pub fn new(
        map: Arc<PlanningMap>,
        start: Pose,
        goal: Goal,
        robot: RobotLimits,
        planner: PlannerKind,
        limits: PlanLimits,
    ) -> Result<Self, PlanError> {
        let mut follower =
            Self { map, robot, planner, limits, goal, path: Vec::new(), next: 0, failed: false };
        follower.path = follower.plan_from(start.position(), goal.position)?;
        Ok(follower)
    }

    fn plan_from(&self, from: Point2, to: Point2) -> Result<Vec<Point2>, PlanError> {
        let mut request = PlanRequest::new(from, to);
        request.planner = self.planner;
        request.robot_radius_m = self.robot.radius_m;
        request.limits = self.limits;
        Ok(plan(&self.map, &request)?.smoothed.points)
    }
}

impl Controller for PathFollower {
    fn global_path(&self) -> &[Point2] {
        &self.path
    }

    fn step(&mut self, observation: &Observation) -> StepOutput {
        let pose = observation.pose;
        let here = pose.position();
        let stop = |mode, local_goal| StepOutput {
            command: VelocityCommand::default(),
            mode,
            local_goal,
            replanned: None,
        };
        if self.failed || self.path.is_empty() {
            return stop(Mode::Failed, here);
        }
        let goal = self.goal.position;
        if (goal - here).norm() < GOAL_TOLERANCE_M {
            return stop(Mode::Arrived, goal);
        }
        while self.next + 1 < self.path.len() && (self.path[self.next] - here).norm() < LOOKAHEAD_M {
            self.next += 1;
        }
        let target = self.path[self.next];
        let bearing = (target.y - here.y).atan2(target.x - here.x);
        let error = normalize_angle(bearing - pose.theta);
        let w = (2.0 * error).clamp(-self.robot.max_yaw_rate_radps, self.robot.max_yaw_rate_radps);
        let v = if error.abs() > 0.8 {
            0.0
        } else {
            self.robot.max_speed_mps.min((goal - here).norm()) * error.cos().max(0.0)
        };
        StepOutput {
            command: VelocityCommand { v_mps: v, w_radps: w },
            mode: Mode::Track,
            local_goal: target,
            replanned: None,
        }
    }
}

impl SessionController for PathFollower {
    fn set_goal(&mut self, from: Pose, goal: Goal) {
        self.goal = goal;
        self.next = 0;
        match self.plan_from(from.position(), goal.position) {
            Ok(path) => {
                self.path = path;
                self.failed = false;
            }
            Err(_) => self.failed = true,
        }
    }
}
