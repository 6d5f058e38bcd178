//! The fleet's rules on a peer the behaviours have judged: in a head-on meeting the robot
//! with the right of way holds its line and the other gives way (evades or steps aside); of
//! two robots that would wait for each other at a crossing, the one that reaches it first
//! goes first ([`goes_first`]). The DWA keeps its safety gap from every peer whatever the
//! verdict, predicting it along its announced arc.

use super::classify::{Judged, Perception, Verdict};
use super::params::BehaviourParams;
use super::tracks::{PeerRole, TrackState};
use crate::geom::{Point2, Real, Vector2};

/// The verdict on peer `t` under the fleet's rules (a sensed track's verdict stands).
pub(super) fn cooperate(t: &TrackState, seen: &Perception, judged: Judged, b: &BehaviourParams) -> Judged {
    let Some(role) = t.peer else { return judged };
    let verdict = match judged.verdict {
        Verdict::Evade if role.right_of_way => Verdict::Ignore,
        Verdict::Wait { .. } if goes_first(seen, t, role, b) => Verdict::Ignore,
        verdict => verdict,
    };
    Judged { verdict, pass: judged.pass.filter(|_| verdict == Verdict::Evade), ..judged }
}

/// One robot on its way to the crossing of two headings: where it is, its heading and its
/// speed.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) struct Approach {
    /// Where it is.
    pub(super) at: Point2,
    /// Its heading, radians.
    pub(super) heading_rad: Real,
    /// Its speed, m/s.
    pub(super) speed_mps: Real,
}

/// Whether `me` goes first at the crossing with the peer `t`: it reaches the crossing of the
/// two headings sooner by more than the margin, or about as soon and has the right of way.
/// Headings that do not cross ahead of both leave it to the right of way. Each robot
/// computes the mirror of the other's comparison from the same poses, so exactly one of
/// two goes first.
fn goes_first(seen: &Perception, t: &TrackState, role: PeerRole, b: &BehaviourParams) -> bool {
    let me = Approach { at: seen.pose.position(), heading_rad: seen.pose.theta, speed_mps: seen.speed_mps };
    let them = Approach { at: t.position, heading_rad: role.heading_rad, speed_mps: t.velocity.norm() };
    first_at_crossing(me, them, role.right_of_way, b.crossing_margin_s, b.crossing_speed_floor_mps)
}

/// [`goes_first`] on plain numbers: the arrival times at the crossing of the two headings,
/// at speeds no lower than `floor_mps`, compared with `margin_s`, and the right of way.
pub(super) fn first_at_crossing(
    me: Approach,
    them: Approach,
    right_of_way: bool,
    margin_s: Real,
    floor_mps: Real,
) -> bool {
    let (u, v) = (unit(me.heading_rad), unit(them.heading_rad));
    let cross = u.perp(&v);
    if cross.abs() < 1e-6 {
        return right_of_way;
    }
    let rel = them.at - me.at;
    // me.at + u a = them.at + v c.
    let (a, c) = (rel.perp(&v) / cross, rel.perp(&u) / cross);
    if a < 0.0 || c < 0.0 {
        return right_of_way;
    }
    let floor = floor_mps.max(1e-3);
    let (mine, theirs) = (a / me.speed_mps.max(floor), c / them.speed_mps.max(floor));
    mine + margin_s < theirs || ((mine - theirs).abs() <= margin_s && right_of_way)
}

fn unit(angle: Real) -> Vector2 {
    Vector2::new(angle.cos(), angle.sin())
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::FRAC_PI_2;

    fn at(x: Real, y: Real, heading_rad: Real, speed_mps: Real) -> Approach {
        Approach { at: Point2::new(x, y), heading_rad, speed_mps }
    }

    #[test]
    fn exactly_one_of_two_robots_goes_first_at_a_crossing() {
        // (me, them): a robot heading +x and one heading +y, meeting at the origin.
        let cases = [
            ("nearer goes first", at(-2.0, 0.0, 0.0, 0.5), at(0.0, -5.0, FRAC_PI_2, 0.5), Some(true)),
            ("faster goes first", at(-3.0, 0.0, 0.0, 0.5), at(0.0, -3.0, FRAC_PI_2, 0.1), Some(true)),
            (
                "about as soon: the right of way decides",
                at(-3.0, 0.0, 0.0, 0.5),
                at(0.0, -3.2, FRAC_PI_2, 0.5),
                None,
            ),
            ("at rest, distances decide", at(-1.0, 0.0, 0.0, 0.0), at(0.0, -2.0, FRAC_PI_2, 0.0), Some(true)),
            (
                "a crossing behind one of them: the right of way",
                at(1.0, 0.0, 0.0, 0.5),
                at(0.0, -2.0, FRAC_PI_2, 0.5),
                None,
            ),
            ("parallel headings: the right of way", at(0.0, 0.0, 0.0, 0.5), at(0.0, 1.0, 0.0, 0.5), None),
        ];
        for (situation, me, them, expected) in cases {
            for right_of_way in [true, false] {
                let mine = first_at_crossing(me, them, right_of_way, 1.0, 0.2);
                let theirs = first_at_crossing(them, me, !right_of_way, 1.0, 0.2);
                assert_ne!(mine, theirs, "{situation}: exactly one goes first");
                assert_eq!(
                    mine,
                    expected.unwrap_or(right_of_way),
                    "{situation}, right of way {right_of_way}"
                );
            }
        }
    }
}
