//! The navigator's tuned numbers: behaviours, replanning, recovery, and the whole configuration.

use crate::geom::Real;
use crate::local::RobotLimits;
use crate::local::dwa::DwaParams;
use crate::plan::{PlanLimits, PlannerKind};

/// The safety-distance behaviours of section 3.5.1.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BehaviourParams {
    /// Whether the behaviours run; `false` is the "classic" controller: plain DWA on the
    /// same global path with the same constant-velocity prediction of the tracks, keeping
    /// only the static margin from them (no safety distance, no wait, follow or evade;
    /// see [`Self::classic_keeps_d`]).
    pub enabled: bool,
    /// The safety distance d: the surface gap kept to moving obstacles, metres.
    pub safety_distance_m: Real,
    /// With the behaviours off, the DWA still keeps d (instead of only its static margin)
    /// from the moving obstacles' predictions: classic at the same safety distance, the
    /// ablation of the behaviours alone (`sim --controller classic --safety-distance M`).
    pub classic_keeps_d: bool,
    /// Below this angle between obstacle motion and path direction the robot follows, degrees.
    pub follow_angle_deg: Real,
    /// Above this angle the robot waits (or evades a head-on obstacle), degrees.
    pub wait_angle_deg: Real,
    /// Hysteresis on both angles, degrees: a track keeps its class until the angle passes
    /// the threshold by this much.
    pub angle_hysteresis_deg: Real,
    /// A track engages the behaviours when its gap is below d + the robot's stopping
    /// distance + this, metres.
    pub engage_margin_m: Real,
    /// An engaged track is released only beyond the engage distance + this, metres.
    pub release_margin_m: Real,
    /// Tracks slower than this count as at rest, m/s.
    pub min_track_speed_mps: Real,
    /// How far ahead a track's predicted motion is checked against the path corridor, seconds.
    pub conflict_horizon_s: Real,
    /// How far ahead a conflicting track is predicted to see whether it clears the
    /// corridor sideways (wait) or not (evade), seconds.
    pub clear_horizon_s: Real,
    /// The engage distance grows by the closing speed times this, seconds.
    pub lead_time_s: Real,
    /// Extra lateral room beyond d when passing an oncoming obstacle, metres.
    pub evade_extra_m: Real,
    /// After passing an oncoming obstacle the robot returns to the path along a reference
    /// that comes back from its offset on a cosine ramp this long, where that is all free
    /// (0: straight for the look-ahead point), metres.
    pub return_ramp_m: Real,
    /// Following aims at a gap of d plus this (or plus [`Self::follow_headway_s`] times the
    /// leader's speed, if more), so a leader that stops or turns back leaves room to react,
    /// metres.
    pub follow_extra_gap_m: Real,
    /// The time headway of following, as in adaptive cruise control: the gap beyond d is
    /// at least the leader's speed times this, so a leader that turns back and walks at the
    /// robot takes about this long to come within d of it, seconds.
    pub follow_headway_s: Real,
    /// Gain of the follow speed cap on the gap error, 1/s.
    pub follow_gain_per_s: Real,
    /// Smallest time a behaviour mode is held before going back to `track`, seconds.
    pub min_dwell_s: Real,
    /// Longest wait before the robot tries to go round, seconds.
    pub max_wait_s: Real,
    /// Longest straight back-off at the lowest (negative) speed that makes waiting keep d
    /// from a track that would reach the robot's stopping point (0: never back off; then
    /// such a track is evaded or avoided), seconds.
    pub max_back_off_s: Real,
    /// The back-offs tried are multiples of this, seconds.
    pub back_off_step_s: Real,
    /// Margin beyond d that waiting (after a back-off) must keep in the prediction, metres.
    pub back_off_margin_m: Real,
    /// Gain of the velocity estimate's low-pass filter (1 = raw finite differences).
    pub velocity_filter_gain: Real,
    /// Tracks unseen for this long are forgotten, seconds.
    pub track_timeout_s: Real,
    /// Most tracks remembered at once: beyond it the longest unseen are forgotten first
    /// (so a stream of fresh ids cannot grow the per-step work without bound).
    pub max_tracks: usize,
    /// The time step of a track's predicted motion checked against the path corridor
    /// ([`Self::conflict_horizon_s`], [`Self::clear_horizon_s`]), seconds.
    pub conflict_step_s: Real,
    /// The time step of the robot's rollouts that check d: passing behind a track, backing
    /// off before waiting, stepping aside, seconds.
    pub rollout_step_s: Real,
    /// A back-off checks room for the body every this much reversing, metres.
    pub back_off_room_step_m: Real,
    /// Weight on the DWA's path terms while evading (1 is tracking's): none, the local goal
    /// beside the obstacle leads.
    pub evade_path_weight_scale: Real,
    /// Weight on the DWA's path terms while avoiding (1 is tracking's).
    pub avoid_path_weight_scale: Real,
    /// Weight on the DWA's path terms while following (1 is tracking's).
    pub follow_path_weight_scale: Real,
    /// A tracking robot farther than this off its path reports `avoid`, metres.
    pub off_path_avoid_m: Real,
    /// A tracking robot farther than this off its path reports `avoid` when its chosen
    /// trajectory also comes near an obstacle ([`Self::near_clearance_fraction`]), metres.
    pub off_path_near_avoid_m: Real,
    /// A trajectory comes near an obstacle when its smallest gap is under this fraction of
    /// the DWA's clearance cap (`DwaParams::clearance_cap_m`).
    pub near_clearance_fraction: Real,
    /// Stepping aside tries sideways shifts of 0 to this many steps, each side in turn.
    pub step_aside_steps: usize,
    /// The sideways step of the shifts stepping aside tries, metres.
    pub step_aside_step_m: Real,
    /// The step-aside point is pushed out from the path in steps of this while the body
    /// has room there, metres.
    pub step_aside_shift_step_m: Real,
    /// Within this of the step-aside point the robot stands, metres.
    pub step_aside_arrived_m: Real,
    /// The way back's reference keeps the body this much clear of the map and the sensed
    /// points, metres.
    pub return_margin_m: Real,
    /// Slowest closing speed assumed when predicting where an evaded obstacle will be met
    /// (so an obstacle walking away is met at a finite time), m/s.
    pub evade_min_closing_mps: Real,
    /// The robot passes an evaded obstacle no nearer along the path than this (or the
    /// look-ahead, if shorter), metres.
    pub evade_pass_ahead_m: Real,
    /// Room beside an evaded obstacle counts up to this when choosing the side, metres.
    pub evade_room_cap_m: Real,
    /// The preference for the side away from where an evaded obstacle will be once passed
    /// counts up to this, metres.
    pub evade_lean_cap_m: Real,
    /// A side once chosen is kept while it has more room than this, metres.
    pub evade_keep_side_room_m: Real,
    /// The other side is chosen only when it scores more than this better (ties go right),
    /// metres.
    pub evade_side_margin_m: Real,
    /// Fleet crossings: of two robots that would wait for each other, the one that reaches
    /// the crossing of their headings sooner by more than this goes first (within it, the
    /// one with the right of way), seconds.
    pub crossing_margin_s: Real,
    /// Fleet crossings: the slowest speed assumed for the arrival times at the crossing
    /// (so robots at rest compare distances), m/s.
    pub crossing_speed_floor_mps: Real,
}

impl Default for BehaviourParams {
    fn default() -> Self {
        Self {
            enabled: true,
            safety_distance_m: 0.3,
            classic_keeps_d: false,
            crossing_margin_s: 1.0,
            crossing_speed_floor_mps: 0.2,
            follow_angle_deg: 15.0,
            wait_angle_deg: 45.0,
            angle_hysteresis_deg: 5.0,
            engage_margin_m: 0.6,
            release_margin_m: 0.3,
            min_track_speed_mps: 0.05,
            conflict_horizon_s: 4.0,
            clear_horizon_s: 15.0,
            lead_time_s: 3.0,
            evade_extra_m: 0.25,
            return_ramp_m: 6.0,
            follow_extra_gap_m: 0.8,
            follow_headway_s: 3.0,
            follow_gain_per_s: 0.8,
            min_dwell_s: 0.5,
            max_wait_s: 20.0,
            max_back_off_s: 6.0,
            back_off_step_s: 0.5,
            back_off_margin_m: 0.05,
            velocity_filter_gain: 0.5,
            track_timeout_s: 1.0,
            max_tracks: 256,
            conflict_step_s: 0.2,
            rollout_step_s: 0.1,
            back_off_room_step_m: 0.05,
            evade_path_weight_scale: 0.0,
            avoid_path_weight_scale: 0.3,
            follow_path_weight_scale: 2.0,
            off_path_avoid_m: 0.3,
            off_path_near_avoid_m: 0.1,
            near_clearance_fraction: 0.5,
            step_aside_steps: 15,
            step_aside_step_m: 0.1,
            step_aside_shift_step_m: 0.05,
            step_aside_arrived_m: 0.05,
            return_margin_m: 0.1,
            evade_min_closing_mps: 0.2,
            evade_pass_ahead_m: 1.0,
            evade_room_cap_m: 0.5,
            evade_lean_cap_m: 0.5,
            evade_keep_side_room_m: 0.05,
            evade_side_margin_m: 0.05,
        }
    }
}

/// Global replanning around sensed static obstacles.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ReplanParams {
    /// Whether the controller replans at all.
    pub enabled: bool,
    /// Fewest seconds between two replans.
    pub cooldown_s: Real,
    /// Obstacles sensed off the map are remembered (for replanning) this long after they
    /// were last seen, unless a sensed ray sees through them first, seconds.
    pub obstacle_ttl_s: Real,
    /// Remembered obstacles of the fleet ([`crate::local::Observation::obstacles`]) within
    /// this far along the path ahead make the robot replan, metres.
    pub obstacle_horizon_m: Real,
    /// The most obstacle cells the robot remembers; the longest unseen go first.
    pub max_obstacle_cells: usize,
    /// Replan when the robot is farther than this from the path, metres.
    pub max_path_deviation_m: Real,
    /// A sensed point within a track's radius plus this is the track's, not a static
    /// obstacle the map lacks, metres.
    pub track_point_margin_m: Real,
}

impl Default for ReplanParams {
    fn default() -> Self {
        Self {
            enabled: true,
            cooldown_s: 2.0,
            obstacle_ttl_s: crate::map::DEFAULT_OBSTACLE_TTL_S,
            obstacle_horizon_m: 8.0,
            max_obstacle_cells: crate::map::MAX_OBSTACLE_CELLS,
            max_path_deviation_m: 2.0,
            track_point_margin_m: 0.1,
        }
    }
}

/// Stuck detection and recovery.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RecoveryParams {
    /// Whether the controller recovers (else it keeps trying).
    pub enabled: bool,
    /// Stuck when the progress along the path stays under `stuck_progress_m` this long, seconds.
    pub stuck_window_s: Real,
    /// Progress that counts, metres.
    pub stuck_progress_m: Real,
    /// Longest rotation in place, seconds.
    pub rotate_s: Real,
    /// Back-off duration at the lowest (negative) speed, seconds.
    pub back_off_s: Real,
    /// Recoveries without progress before the controller gives up (`failed`).
    pub max_recoveries: usize,
    /// The rotation ends once the heading is within this of the local goal's direction, rad.
    pub rotate_aligned_rad: Real,
    /// The back-off needs room for the body this far behind the robot, metres.
    pub back_off_room_m: Real,
    /// Progress farther than this along the path resets the count of recoveries, metres.
    pub recovered_progress_m: Real,
}

impl Default for RecoveryParams {
    fn default() -> Self {
        Self {
            enabled: true,
            stuck_window_s: 6.0,
            stuck_progress_m: 0.15,
            rotate_s: 3.0,
            back_off_s: 1.0,
            max_recoveries: 6,
            rotate_aligned_rad: 0.3,
            back_off_room_m: 0.3,
            recovered_progress_m: 1.0,
        }
    }
}

/// Everything the navigator needs besides the map, start and goal.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NavigatorConfig {
    /// Kinematic limits.
    pub robot: RobotLimits,
    /// DWA sampling and weights.
    pub dwa: DwaParams,
    /// Safety-distance behaviours.
    pub behaviours: BehaviourParams,
    /// Which global planner.
    pub planner: PlannerKind,
    /// Arrival when the robot centre is this close to the goal, metres.
    pub arrival_tolerance_m: Real,
    /// Arrival also needs the heading within this of the goal's, when the goal has one, rad.
    pub arrival_heading_tolerance_rad: Option<Real>,
    /// Distance of the local goal ahead of the robot's projection on the path, metres.
    pub lookahead_m: Real,
    /// Extra clearance the global planner keeps beyond the robot radius, metres.
    pub plan_margin_m: Real,
    /// Largest curvature of the smoothed global path, 1/m.
    pub max_curvature_per_m: Real,
    /// Whether unknown map cells are traversable for the global planner.
    pub unknown_is_free: bool,
    /// Bounds on every global search: the first plan, new goals and replans (none by
    /// default; the service sets its own).
    pub plan_limits: PlanLimits,
    /// Replanning.
    pub replan: ReplanParams,
    /// Recovery.
    pub recovery: RecoveryParams,
    /// On a new path the robot first turns on the spot towards it when its heading is off
    /// the direction to the local goal by more than this, until it is within
    /// [`ALIGNED_RAD`] (`None`: it sets off along the DWA's arcs at once), rad.
    pub align_heading_rad: Option<Real>,
}

/// The heading error at which turning on the spot towards a new path ends, rad (10 deg).
pub const ALIGNED_RAD: Real = 0.175;

impl Default for NavigatorConfig {
    /// A small indoor robot ([`RobotLimits::default`]) with the real-robot DWA preset.
    fn default() -> Self {
        Self {
            robot: RobotLimits::default(),
            dwa: DwaParams::default(),
            behaviours: BehaviourParams::default(),
            planner: PlannerKind::Improved,
            arrival_tolerance_m: 0.15,
            arrival_heading_tolerance_rad: Some(0.2),
            lookahead_m: 1.0,
            plan_margin_m: 0.15,
            max_curvature_per_m: 2.0,
            unknown_is_free: false,
            plan_limits: PlanLimits::default(),
            replan: ReplanParams::default(),
            recovery: RecoveryParams::default(),
            align_heading_rad: Some(std::f64::consts::FRAC_PI_4),
        }
    }
}

impl NavigatorConfig {
    /// The section 5.2 robot and DWA figures (docs/paper.md, section 2.4), with the behaviours on.
    pub fn paper() -> Self {
        Self {
            robot: RobotLimits::paper(),
            dwa: DwaParams::paper(),
            arrival_tolerance_m: 0.3,
            lookahead_m: 1.5,
            max_curvature_per_m: 1.0,
            ..Self::default()
        }
    }

    /// The same configuration with the safety-distance behaviours off: the classic DWA.
    pub fn classic(mut self) -> Self {
        self.behaviours.enabled = false;
        self
    }
}
