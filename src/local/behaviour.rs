//! What the robot is doing, one value per step ([`Behaviour`]), and the coarse mode the
//! wire reports for it ([`Mode`]).

use crate::geom::{Point2, Real};

pub use super::navigator::RecoveryPhase;

/// What the controller is doing.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "service", derive(serde::Serialize, serde::Deserialize, utoipa::ToSchema))]
#[cfg_attr(feature = "service", serde(rename_all = "lowercase"))]
pub enum Mode {
    /// Following the global path.
    #[default]
    Track,
    /// Holding still until a crossing or oncoming obstacle clears the path.
    Wait,
    /// Behind an obstacle moving the same way, speed capped to keep the safety gap.
    Follow,
    /// Evading an obstacle coming head-on along the path, which will not clear it: the
    /// robot passes beside it, towards a local goal off the path (or steps aside).
    Evade,
    /// Ordinary DWA avoidance: an obstacle that reaches the robot or crosses the path at an
    /// angle, or the robot off its path near an obstacle.
    Avoid,
    /// Stuck or oscillating: rotating, backing off or replanning.
    Recover,
    /// At the goal.
    Arrived,
    /// No way to the goal.
    Failed,
}

impl Mode {
    /// The name used on the wire and in reports.
    pub fn name(self) -> &'static str {
        match self {
            Self::Track => "track",
            Self::Wait => "wait",
            Self::Follow => "follow",
            Self::Evade => "evade",
            Self::Avoid => "avoid",
            Self::Recover => "recover",
            Self::Arrived => "arrived",
            Self::Failed => "failed",
        }
    }
}

/// The side of the path an obstacle is passed on, looking along the path.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Side {
    /// To the left of the path (the robot keeps the obstacle on its right).
    Left,
    /// To the right of the path.
    Right,
}

impl Side {
    /// The side of a signed offset to the left of the path (left +1, right -1).
    pub fn of(sign: Real) -> Self {
        if sign >= 0.0 { Self::Left } else { Self::Right }
    }
}

/// What the robot is doing this step, with whom and since when: the one value a step
/// reports ([`crate::local::StepOutput::behaviour`]); its [`Behaviour::mode`] is the wire's
/// `mode`. Track ids are the observations' ids.
#[derive(Clone, Debug, Default, PartialEq)]
pub enum Behaviour {
    /// Following the path.
    #[default]
    Tracking,
    /// Following the path back onto it after a pass, on a ramp from where the pass left it.
    Returning,
    /// Turning on the spot onto a new path before driving it.
    Aligning,
    /// Within the goal tolerance, turning to the goal heading or braking to a stand.
    Arriving,
    /// Behind a leader going the same way, at the follow gap (`leader` is `None` while a
    /// follow is held for its dwell after the leader has gone).
    Following {
        /// The track followed.
        leader: Option<String>,
    },
    /// Standing still for a track that will clear the path.
    Waiting {
        /// The nearest track waited for (`None` while a wait is held for its dwell).
        track: Option<String>,
        /// When the wait began, seconds of controller time.
        since_s: Real,
    },
    /// Passing an oncoming track beside the path.
    Evading {
        /// The track passed.
        track: String,
        /// The side of the path it is passed on.
        side: Side,
    },
    /// Stepping aside from an oncoming track to a spot that keeps the safety distance, then
    /// standing there while it passes.
    SteppingAside {
        /// The track given way to.
        track: String,
        /// The spot, world metres.
        to: Point2,
        /// Whether the robot stands at the spot.
        standing: bool,
    },
    /// Giving way to a robot of the fleet with the right of way where there is no spot to
    /// step aside to: backing off straight until there is one.
    BackingOff {
        /// The robot given way to.
        track: String,
    },
    /// Plain DWA avoidance: a track left to the DWA, or the robot off its path near an
    /// obstacle.
    Avoiding,
    /// Stuck: recovering, in this phase.
    Recovering {
        /// The phase under way.
        phase: RecoveryPhase,
    },
    /// At the goal, standing.
    Arrived,
    /// No way to the goal (final).
    Failed,
}

impl Behaviour {
    /// The wire's mode for it. Stepping aside is `evade` on the way and `wait` at the spot;
    /// aligning, arriving and returning are `track`.
    pub fn mode(&self) -> Mode {
        match self {
            Self::Tracking | Self::Returning | Self::Aligning | Self::Arriving => Mode::Track,
            Self::Following { .. } => Mode::Follow,
            Self::Waiting { .. } | Self::SteppingAside { standing: true, .. } => Mode::Wait,
            Self::Evading { .. } | Self::SteppingAside { standing: false, .. } | Self::BackingOff { .. } => {
                Mode::Evade
            }
            Self::Avoiding => Mode::Avoid,
            Self::Recovering { .. } => Mode::Recover,
            Self::Arrived => Mode::Arrived,
            Self::Failed => Mode::Failed,
        }
    }

    /// The track the robot gives way to or follows, when there is one.
    pub fn track(&self) -> Option<&str> {
        match self {
            Self::Following { leader: track } | Self::Waiting { track, .. } => track.as_deref(),
            Self::Evading { track, .. } | Self::SteppingAside { track, .. } | Self::BackingOff { track } => {
                Some(track)
            }
            _ => None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_behaviour_has_one_mode_and_stepping_aside_is_evade_then_wait() {
        let r = || "r2".to_string();
        let to = Point2::new(1.0, 2.0);
        let cases = [
            (Behaviour::Tracking, Mode::Track),
            (Behaviour::Returning, Mode::Track),
            (Behaviour::Aligning, Mode::Track),
            (Behaviour::Arriving, Mode::Track),
            (Behaviour::Following { leader: Some(r()) }, Mode::Follow),
            (Behaviour::Waiting { track: None, since_s: 1.0 }, Mode::Wait),
            (Behaviour::Evading { track: r(), side: Side::Left }, Mode::Evade),
            (Behaviour::SteppingAside { track: r(), to, standing: false }, Mode::Evade),
            (Behaviour::SteppingAside { track: r(), to, standing: true }, Mode::Wait),
            (Behaviour::BackingOff { track: r() }, Mode::Evade),
            (Behaviour::Avoiding, Mode::Avoid),
            (Behaviour::Recovering { phase: RecoveryPhase::Rotate { until_s: 2.0 } }, Mode::Recover),
            (Behaviour::Arrived, Mode::Arrived),
            (Behaviour::Failed, Mode::Failed),
        ];
        for (behaviour, mode) in cases {
            assert_eq!(behaviour.mode(), mode, "{behaviour:?}");
        }
    }

    #[test]
    fn the_track_given_way_to_is_named() {
        assert_eq!(Behaviour::Evading { track: "r2".into(), side: Side::Right }.track(), Some("r2"));
        assert_eq!(Behaviour::Following { leader: None }.track(), None);
        assert_eq!(Behaviour::Avoiding.track(), None);
        assert_eq!((Side::of(1.0), Side::of(-1.0)), (Side::Left, Side::Right));
    }
}
