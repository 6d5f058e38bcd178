//! The keep-out zones of one map, its revision and the planning map derived from them.
//!
//! A map's zones are persisted beside the uploads as `<data-dir>/zones/<map id>.json`
//! (`{"revision", "zones"}`), written atomically like an upload (temporary file, fsync,
//! rename, fsync of the folder; a failed write leaves the old file and changes nothing),
//! and reloaded at start. Every change (a zone added, deleted or expired) raises the
//! revision by one and drops the cached planning map; the next plan builds it again,
//! on the blocking pool ([`MapZones::planning_map`]), from the base map, which is never
//! changed. Expired zones are removed lazily, by the first access at or after their
//! expiry: every plan and every session's update looks ([`MapZones::changed_since`]
//! reads two atomics), so none uses a zone past its expiry.
//!
//! Every method that may write (all but [`MapZones::changed_since`]) is blocking I/O.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};

use super::store::{StoreError, stage_file};
use crate::map::{Polygon, PolygonError};
use crate::plan::PlanningMap;
use crate::wire::ZoneInfo;

/// Seconds since the Unix epoch, now (the service's clock for zone expiry).
pub fn unix_now_s() -> f64 {
    std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0.0, |d| d.as_secs_f64())
}

/// Why a zone could not be added or deleted.
#[derive(Debug, thiserror::Error)]
pub enum ZoneError {
    /// The polygon is not a valid zone on this map.
    #[error("polygon: {0}")]
    Polygon(#[from] PolygonError),
    /// The map holds the most zones allowed.
    #[error("map `{map_id}` already has {max} keep-out zones, the limit; delete one first")]
    TooMany {
        /// The map.
        map_id: String,
        /// The limit.
        max: usize,
    },
    /// No zone has this id.
    #[error("map `{map_id}` has no keep-out zone `{zone_id}`")]
    NotFound {
        /// The map.
        map_id: String,
        /// The zone asked for.
        zone_id: String,
    },
    /// The zones file could not be written; nothing changed.
    #[error(transparent)]
    Store(#[from] StoreError),
}

/// What a zones file holds.
#[derive(serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct ZoneFile {
    revision: u64,
    zones: Vec<ZoneInfo>,
}

/// One zone: as answered, and as the planner rasterises it.
#[derive(Debug)]
struct Zone {
    info: ZoneInfo,
    polygon: Polygon,
}

#[derive(Debug, Default)]
struct ZoneState {
    revision: u64,
    zones: Vec<Zone>,
    /// The base map with the zones, built on first use after a change.
    derived: Option<Arc<PlanningMap>>,
}

/// The zones of one map (see the module's header).
#[derive(Debug)]
pub struct MapZones {
    map_id: String,
    file: PathBuf,
    state: Mutex<ZoneState>,
    /// The revision, readable without the lock.
    revision: AtomicU64,
    /// The earliest expiry of a zone in force, as `f64` bits (infinity: none).
    next_expiry: AtomicU64,
}

impl MapZones {
    /// The zones of map `map_id`, read from `dir/<map_id>.json` when it exists (a file
    /// that does not read is logged and ignored; zones expired at `now_s` are dropped).
    /// Stored zones were checked when they were added and are not held to today's vertex
    /// limit.
    pub fn load(dir: &Path, map_id: &str, now_s: f64) -> Self {
        let zones = Self {
            map_id: map_id.to_owned(),
            file: dir.join(format!("{map_id}.json")),
            state: Mutex::new(ZoneState::default()),
            revision: AtomicU64::new(0),
            next_expiry: AtomicU64::new(f64::INFINITY.to_bits()),
        };
        let text = match std::fs::read_to_string(&zones.file) {
            Ok(text) => text,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return zones,
            Err(error) => {
                tracing::warn!(file = %zones.file.display(), %error, "zones file unreadable; no zones");
                return zones;
            }
        };
        match serde_json::from_str::<ZoneFile>(&text) {
            Ok(file) => {
                let mut state = zones.lock();
                state.revision = file.revision;
                for info in file.zones {
                    let vertices =
                        info.polygon.iter().map(|&[x, y]| crate::geom::Point2::new(x, y)).collect();
                    match Polygon::try_new(vertices, usize::MAX) {
                        Ok(polygon) => state.zones.push(Zone { info, polygon }),
                        Err(error) => {
                            tracing::warn!(map = map_id, zone = info.id, %error, "stored zone skipped")
                        }
                    }
                }
                zones.purge(&mut state, now_s);
                zones.publish(&state);
                tracing::info!(
                    map = map_id,
                    zones = state.zones.len(),
                    revision = state.revision,
                    "zones loaded"
                );
            }
            Err(error) => tracing::warn!(file = %zones.file.display(), %error, "zones file skipped"),
        }
        zones
    }

    fn lock(&self) -> MutexGuard<'_, ZoneState> {
        self.state.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// The revision, without looking for expired zones.
    pub fn revision(&self) -> u64 {
        self.revision.load(Ordering::Acquire)
    }

    /// Whether a caller that saw revision `seen` must look again at `now_s`: the revision
    /// moved on, or a zone has expired since. Two atomic reads, no lock, no I/O.
    pub fn changed_since(&self, seen: u64, now_s: f64) -> bool {
        self.revision() != seen || now_s >= f64::from_bits(self.next_expiry.load(Ordering::Acquire))
    }

    /// The revision and the zones in force at `now_s`, oldest first.
    pub fn list(&self, now_s: f64) -> (u64, Vec<ZoneInfo>) {
        let mut state = self.lock();
        self.purge(&mut state, now_s);
        (state.revision, state.zones.iter().map(|z| z.info.clone()).collect())
    }

    /// The revision at `now_s` and the map a planner sees then: `base` itself without
    /// zones, else `base` with the zones as occupied cells
    /// ([`PlanningMap::with_keep_out`]), built once per revision.
    pub fn planning_map(&self, base: &Arc<PlanningMap>, now_s: f64) -> (u64, Arc<PlanningMap>) {
        let mut state = self.lock();
        self.purge(&mut state, now_s);
        if state.zones.is_empty() {
            return (state.revision, base.clone());
        }
        if let Some(derived) = &state.derived {
            return (state.revision, derived.clone());
        }
        let polygons: Vec<Polygon> = state.zones.iter().map(|z| z.polygon.clone()).collect();
        let derived = Arc::new(PlanningMap::with_keep_out(base.clone(), &polygons));
        state.derived = Some(derived.clone());
        (state.revision, derived)
    }

    /// Adds a zone on `base`'s grid (it must meet a cell of it), unless the map holds
    /// `max_zones` already: persisted, then in force. Its id is `z` and the new revision.
    pub fn add(
        &self,
        base: &PlanningMap,
        polygon: Polygon,
        name: Option<String>,
        expires_at: Option<f64>,
        (max_zones, now_s): (usize, f64),
    ) -> Result<ZoneInfo, ZoneError> {
        polygon.for_each_cell(base.grid(), |_| {})?;
        let mut state = self.lock();
        self.purge(&mut state, now_s);
        if state.zones.len() >= max_zones {
            return Err(ZoneError::TooMany { map_id: self.map_id.clone(), max: max_zones });
        }
        let revision = state.revision + 1;
        let info = ZoneInfo {
            id: format!("z{revision}"),
            polygon: polygon.vertices().iter().map(|p| [p.x, p.y]).collect(),
            name,
            expires_at,
            map_revision: revision,
        };
        let mut infos: Vec<ZoneInfo> = state.zones.iter().map(|z| z.info.clone()).collect();
        infos.push(info.clone());
        self.persist(revision, infos)?;
        state.zones.push(Zone { info: info.clone(), polygon });
        self.changed(&mut state, revision);
        Ok(info)
    }

    /// Deletes zone `zone_id`: persisted, then out of force. The new revision.
    pub fn delete(&self, zone_id: &str, now_s: f64) -> Result<u64, ZoneError> {
        let mut state = self.lock();
        self.purge(&mut state, now_s);
        let Some(at) = state.zones.iter().position(|z| z.info.id == zone_id) else {
            return Err(ZoneError::NotFound { map_id: self.map_id.clone(), zone_id: zone_id.to_owned() });
        };
        let revision = state.revision + 1;
        let infos = state.zones.iter().filter(|z| z.info.id != zone_id).map(|z| z.info.clone()).collect();
        self.persist(revision, infos)?;
        state.zones.remove(at);
        self.changed(&mut state, revision);
        Ok(revision)
    }

    /// Removes the zones `state` holds that have expired at `now_s`, as a change: the
    /// file is rewritten (a failure is logged: the zones are out of force anyway, and the
    /// next start drops them again).
    fn purge(&self, state: &mut ZoneState, now_s: f64) {
        let before = state.zones.len();
        state.zones.retain(|z| z.info.expires_at.is_none_or(|at| now_s < at));
        if state.zones.len() == before {
            return;
        }
        let revision = state.revision + 1;
        let infos = state.zones.iter().map(|z| z.info.clone()).collect();
        if let Err(error) = self.persist(revision, infos) {
            tracing::warn!(map = self.map_id, %error, "expired zones could not be removed from disk");
        }
        tracing::info!(map = self.map_id, expired = before - state.zones.len(), revision, "zones expired");
        self.changed(state, revision);
    }

    /// A change took the zones to `revision`: the cache goes, the atomics follow.
    fn changed(&self, state: &mut ZoneState, revision: u64) {
        state.revision = revision;
        state.derived = None;
        self.publish(state);
    }

    fn publish(&self, state: &ZoneState) {
        let next = state.zones.iter().filter_map(|z| z.info.expires_at).fold(f64::INFINITY, f64::min);
        self.next_expiry.store(next.to_bits(), Ordering::Release);
        self.revision.store(state.revision, Ordering::Release);
    }

    /// Writes the zones file atomically.
    fn persist(&self, revision: u64, zones: Vec<ZoneInfo>) -> Result<(), StoreError> {
        let file = ZoneFile { revision, zones };
        stage_file(&self.file, |out| serde_json::to_writer(out, &file).map_err(std::io::Error::from))?
            .commit()
    }

    /// Removes the zones file (the map is deleted).
    pub fn remove_file(&self) -> Result<(), StoreError> {
        match std::fs::remove_file(&self.file) {
            Ok(()) => Ok(()),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(()),
            Err(source) => Err(StoreError::Io { path: self.file.clone(), source }),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geom::Point2;
    use crate::map::OccupancyGrid;

    fn square(x0: f64, y0: f64, side: f64) -> Polygon {
        let points = [(x0, y0), (x0 + side, y0), (x0 + side, y0 + side), (x0, y0 + side)];
        Polygon::try_new(points.map(|(x, y)| Point2::new(x, y)).to_vec(), 8).unwrap()
    }

    #[test]
    fn changes_raise_the_revision_persist_and_expire() {
        let dir = std::env::temp_dir().join(format!("fusion-nav-zones-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let base = Arc::new(PlanningMap::new(OccupancyGrid::free(10, 10, 1.0, Point2::origin())));
        let zones = MapZones::load(&dir, "m", 0.0);
        assert_eq!(zones.planning_map(&base, 0.0).0, 0);
        assert!(Arc::ptr_eq(&zones.planning_map(&base, 0.0).1, &base), "no zones: the base map");
        let a = zones.add(&base, square(1.0, 1.0, 2.0), None, None, (2, 0.0)).unwrap();
        let b = zones.add(&base, square(5.0, 5.0, 2.0), Some("b".into()), Some(100.0), (2, 0.0)).unwrap();
        assert_eq!((a.id.as_str(), b.id.as_str(), b.map_revision), ("z1", "z2", 2));
        let full = zones.add(&base, square(1.0, 5.0, 1.0), None, None, (2, 0.0)).unwrap_err();
        assert!(matches!(full, ZoneError::TooMany { max: 2, .. }), "{full}");
        let off = zones.add(&base, square(50.0, 50.0, 1.0), None, None, (9, 0.0)).unwrap_err();
        assert!(matches!(off, ZoneError::Polygon(PolygonError::OffTheMap(..))), "{off}");
        let (revision, map) = zones.planning_map(&base, 50.0);
        assert_eq!(revision, 2);
        assert!(map.in_keep_out(crate::map::Cell::new(6, 6)) && map.in_keep_out(crate::map::Cell::new(2, 2)));
        assert!(Arc::ptr_eq(&map, &zones.planning_map(&base, 50.0).1), "cached per revision");
        assert!(!zones.changed_since(2, 99.0) && zones.changed_since(2, 100.0));
        // Reloaded as written; at 100 s `b` has expired.
        let again = MapZones::load(&dir, "m", 50.0);
        assert_eq!(again.list(50.0), (2, vec![a.clone(), b]));
        assert_eq!(again.list(100.0), (3, vec![a.clone()]));
        assert_eq!(MapZones::load(&dir, "m", 0.0).list(0.0), (3, vec![a]), "the expiry is on disk");
        assert_eq!(again.delete("z1", 100.0).unwrap(), 4);
        assert!(matches!(again.delete("z1", 100.0), Err(ZoneError::NotFound { .. })));
        assert!(Arc::ptr_eq(&again.planning_map(&base, 100.0).1, &base));
        assert!(!dir.join("m.json.tmp").exists());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
