//! Keep-out zones on the wire: the body of `POST /v1/maps/{id}/zones` ([`ZoneCreate`]),
//! a zone as stored and answered ([`ZoneInfo`]) and `GET /v1/maps/{id}/zones`
//! ([`ZoneList`]). The polygon itself is checked by the core ([`crate::map::Polygon`]);
//! the name and expiry here ([`ZoneCreate::check`]).

use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

use crate::geom::Point2;

/// Longest zone name, bytes of UTF-8.
pub const ZONE_NAME_MAX_BYTES: usize = 128;
/// Shortest expiry a zone may be given, seconds.
pub const ZONE_MIN_EXPIRY_S: f64 = 1.0;

/// `POST /v1/maps/{id}/zones`: a keep-out zone to add. Keys other than these are refused.
#[derive(Clone, Debug, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct ZoneCreate {
    /// The polygon's vertices `[x, y]`, world metres, in order (either orientation; the
    /// last joins the first): 3 to `--zone-max-vertices` (default 128) of them, each
    /// within 1e6 m of the origin in x and y, no vertex repeating the one before, no two
    /// edges crossing, an area of at least 1e-6 m^2, and overlapping the map.
    #[schema(example = json!([[2.0, 1.0], [4.0, 1.0], [4.0, 3.0], [2.0, 3.0]]))]
    pub polygon: Vec<[f64; 2]>,
    /// A name for people, at most 128 bytes.
    #[serde(default)]
    #[schema(max_length = 128, example = "spill in aisle 3")]
    pub name: Option<String>,
    /// Seconds from now until the zone expires and stops applying: 1 to
    /// `--zone-max-expiry-s` (default 2592000, 30 days). Absent: it never expires.
    #[serde(default)]
    #[schema(minimum = 1.0, example = 600.0)]
    pub expires_in_s: Option<f64>,
}

impl ZoneCreate {
    /// The polygon's vertices as points.
    pub fn vertices(&self) -> Vec<Point2> {
        self.polygon.iter().map(|&[x, y]| Point2::new(x, y)).collect()
    }

    /// Checks the name's length and the expiry's range (at most `max_expiry_s`): the
    /// message names the field and the limit.
    pub fn check(&self, max_expiry_s: f64) -> Result<(), String> {
        if let Some(name) = &self.name
            && name.len() > ZONE_NAME_MAX_BYTES
        {
            return Err(format!(
                "name is {} bytes, more than the limit of {ZONE_NAME_MAX_BYTES}",
                name.len()
            ));
        }
        if let Some(s) = self.expires_in_s
            && !(s.is_finite() && (ZONE_MIN_EXPIRY_S..=max_expiry_s).contains(&s))
        {
            return Err(format!(
                "expires_in_s must lie in [{ZONE_MIN_EXPIRY_S}, {max_expiry_s}] seconds, got {s}"
            ));
        }
        Ok(())
    }
}

/// A keep-out zone of a map: what `POST` answers and `GET` lists.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct ZoneInfo {
    /// Its id, unique within the map (`z` and the revision that made it).
    #[schema(example = "z3")]
    pub id: String,
    /// The polygon's vertices `[x, y]`, world metres, as given.
    pub polygon: Vec<[f64; 2]>,
    /// Its name, if it was given one.
    pub name: Option<String>,
    /// When it expires, seconds since the Unix epoch (UTC, fractional); `null` when it
    /// never does. From then on it applies to no plan and no session, and it is removed.
    pub expires_at: Option<f64>,
    /// The map's revision that adding this zone made.
    pub map_revision: u64,
}

/// `GET /v1/maps/{id}/zones`: the zones in force.
#[derive(Clone, Debug, Serialize, Deserialize, ToSchema)]
pub struct ZoneList {
    /// The map.
    pub map_id: String,
    /// The map's revision: 0 for a map whose zones never changed, one more with every zone
    /// added, deleted or expired.
    pub map_revision: u64,
    /// Every zone not yet expired, oldest first.
    pub zones: Vec<ZoneInfo>,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_body_is_strict_and_its_name_and_expiry_are_checked() {
        let error = serde_json::from_str::<ZoneCreate>(r#"{"polygon": [], "expires": 3}"#).unwrap_err();
        assert!(error.to_string().contains("unknown field `expires`"), "{error}");
        let zone = |name: &str, expiry: Option<f64>| ZoneCreate {
            polygon: vec![],
            name: Some(name.into()),
            expires_in_s: expiry,
        };
        assert_eq!(zone("a", Some(10.0)).check(60.0), Ok(()));
        let long = "x".repeat(129);
        assert_eq!(
            zone(&long, None).check(60.0),
            Err("name is 129 bytes, more than the limit of 128".into())
        );
        for bad in [0.5, 61.0, -1.0] {
            let message = zone("a", Some(bad)).check(60.0).unwrap_err();
            assert!(message.starts_with("expires_in_s must lie in [1, 60] seconds"), "{message}");
        }
    }
}
