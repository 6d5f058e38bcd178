//! The map store: bundled maps (read-only, from `--maps-dir`) and uploaded maps (persisted
//! atomically in `--data-dir`, reloaded at start).
//!
//! An upload is kept on disk as the JSON body it arrived in (`<data-dir>/maps/<id>.json`),
//! written to a temporary file, fsynced, renamed into place and the folder fsynced, so a
//! crash leaves either the whole map or nothing; leftover temporary files are removed at
//! start. Each map's keep-out zones are kept alike in `<data-dir>/zones/<id>.json`
//! ([`MapZones`]), for bundled maps too.

use std::collections::BTreeMap;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::{Arc, RwLock};

use super::zones::{MapZones, unix_now_s};
use crate::map::OccupancyGrid;
use crate::plan::PlanningMap;
use crate::wire::{MapKind, MapUpload};

/// One map of the store.
#[derive(Debug)]
pub struct StoredMap {
    /// Its id (the file stem for bundled maps).
    pub id: String,
    /// Its name.
    pub name: String,
    /// Where it came from.
    pub kind: MapKind,
    /// The format it was read from (`ros`, `movingai`, `grid`).
    pub format: String,
    /// The grid, ready for planning (clearance computed on first use), without zones.
    pub map: Arc<PlanningMap>,
    /// Its keep-out zones and revision; plans run on [`MapZones::planning_map`].
    pub zones: MapZones,
}

/// Why the store could not do something.
#[derive(Debug, thiserror::Error)]
pub enum StoreError {
    /// No map has this id.
    #[error("no map with id `{0}`")]
    NotFound(String),
    /// The map is bundled, hence read-only.
    #[error("map `{0}` is bundled with the service and cannot be deleted")]
    ReadOnly(String),
    /// The data folder could not be written or read.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file or folder.
        path: PathBuf,
        /// The OS error.
        #[source]
        source: std::io::Error,
    },
}

/// The maps the service knows, by id.
#[derive(Debug)]
pub struct MapStore {
    uploads_dir: PathBuf,
    zones_dir: PathBuf,
    maps: RwLock<BTreeMap<String, Arc<StoredMap>>>,
}

/// Extensions of the files the maps folder may hold as maps (a ROS map is its `.yaml`).
const BUNDLED_EXTENSIONS: [&str; 4] = ["yaml", "yml", "map", "json"];

impl MapStore {
    /// Opens the store: loads every supported file of `maps_dir` (a missing folder, or a
    /// file that fails to load, is logged and skipped) and every upload in
    /// `data_dir/maps` (creating it; leftover temporary files are removed), each with its
    /// zones from `data_dir/zones`.
    pub fn open(maps_dir: &Path, data_dir: &Path) -> Result<Self, StoreError> {
        let uploads_dir = data_dir.join("maps");
        let zones_dir = data_dir.join("zones");
        for dir in [&uploads_dir, &zones_dir] {
            std::fs::create_dir_all(dir).map_err(|source| StoreError::Io { path: dir.clone(), source })?;
        }
        remove_temporary_files(&zones_dir);
        let store = Self { uploads_dir, zones_dir, maps: RwLock::new(BTreeMap::new()) };
        store.load_bundled(maps_dir);
        store.load_uploads()?;
        Ok(store)
    }

    fn load_bundled(&self, maps_dir: &Path) {
        let entries = match std::fs::read_dir(maps_dir) {
            Ok(entries) => entries,
            Err(error) => {
                tracing::warn!(dir = %maps_dir.display(), %error, "no bundled maps");
                return;
            }
        };
        let mut paths: Vec<PathBuf> = entries.filter_map(|e| e.ok().map(|e| e.path())).collect();
        paths.sort();
        for path in paths {
            let Some(ext) = path.extension().and_then(|e| e.to_str()) else { continue };
            if !BUNDLED_EXTENSIONS.contains(&ext.to_ascii_lowercase().as_str()) {
                continue;
            }
            let Some(id) = path.file_stem().and_then(|s| s.to_str()).map(str::to_owned) else { continue };
            match crate::map::load(&path) {
                Ok(grid) => {
                    let format = match ext {
                        "map" => "movingai",
                        "json" => "grid",
                        _ => "ros",
                    };
                    tracing::info!(id, width = grid.width(), height = grid.height(), "bundled map loaded");
                    self.insert(StoredMap {
                        zones: self.zones_of(&id),
                        id: id.clone(),
                        name: id,
                        kind: MapKind::Bundled,
                        format: format.into(),
                        map: Arc::new(PlanningMap::new(grid)),
                    });
                }
                Err(error) => tracing::warn!(file = %path.display(), %error, "bundled map skipped"),
            }
        }
    }

    fn load_uploads(&self) -> Result<(), StoreError> {
        let dir = &self.uploads_dir;
        let entries =
            std::fs::read_dir(dir).map_err(|source| StoreError::Io { path: dir.clone(), source })?;
        let mut paths: Vec<PathBuf> = entries.filter_map(|e| e.ok().map(|e| e.path())).collect();
        paths.sort();
        for path in paths {
            let name = path.file_name().and_then(|n| n.to_str()).unwrap_or_default().to_owned();
            if name.ends_with(".tmp") {
                tracing::warn!(file = %path.display(), "removing a half-written upload");
                let _ = std::fs::remove_file(&path);
                continue;
            }
            let Some(id) = name.strip_suffix(".json") else { continue };
            match Self::read_upload(&path) {
                Ok((upload, grid)) => {
                    if self.get(id).is_some() {
                        tracing::warn!(id, "upload shadowed by a bundled map of the same id; skipped");
                        continue;
                    }
                    self.insert(StoredMap {
                        zones: self.zones_of(id),
                        id: id.to_owned(),
                        name: upload.name,
                        kind: MapKind::Uploaded,
                        format: upload.source.format().into(),
                        map: Arc::new(PlanningMap::new(grid)),
                    });
                }
                Err(error) => tracing::warn!(file = %path.display(), %error, "stored upload skipped"),
            }
        }
        Ok(())
    }

    fn read_upload(path: &Path) -> Result<(MapUpload, OccupancyGrid), String> {
        let text = std::fs::read_to_string(path).map_err(|e| e.to_string())?;
        let upload: MapUpload = serde_json::from_str(&text).map_err(|e| e.to_string())?;
        let grid =
            // A stored upload was accepted under the limit of its day; it is not checked again.
            upload.source.decode(&format!("stored upload {}", path.display()), usize::MAX).map_err(|e| e.to_string())?;
        Ok((upload, grid))
    }

    /// The zones of map `id`, from its file when there is one.
    fn zones_of(&self, id: &str) -> MapZones {
        MapZones::load(&self.zones_dir, id, unix_now_s())
    }

    fn insert(&self, map: StoredMap) -> Arc<StoredMap> {
        let map = Arc::new(map);
        self.maps.write().unwrap_or_else(|e| e.into_inner()).insert(map.id.clone(), map.clone());
        map
    }

    /// The map with this id.
    pub fn get(&self, id: &str) -> Option<Arc<StoredMap>> {
        self.maps.read().unwrap_or_else(|e| e.into_inner()).get(id).cloned()
    }

    /// Every map, by id.
    pub fn list(&self) -> Vec<Arc<StoredMap>> {
        self.maps.read().unwrap_or_else(|e| e.into_inner()).values().cloned().collect()
    }

    /// Adds a map that is not backed by a file (tests, embedding): it behaves as bundled.
    pub fn insert_bundled(&self, id: &str, grid: OccupancyGrid) -> Arc<StoredMap> {
        self.insert(StoredMap {
            zones: self.zones_of(id),
            id: id.to_owned(),
            name: id.to_owned(),
            kind: MapKind::Bundled,
            format: "grid".into(),
            map: Arc::new(PlanningMap::new(grid)),
        })
    }

    /// Stores a decoded upload: persists it atomically, then makes it visible. Blocking I/O.
    /// It is [`Self::stage_upload`] and [`StagedUpload::commit`] in a row.
    pub fn add_upload(&self, upload: MapUpload, grid: OccupancyGrid) -> Result<Arc<StoredMap>, StoreError> {
        self.stage_upload(upload, grid)?.commit()
    }

    /// The first half of [`Self::add_upload`]: writes the upload to a temporary file in the
    /// uploads folder and fsyncs it, but neither renames it into place nor makes it visible.
    /// A crash here leaves only the temporary file, which [`Self::open`] removes. Blocking I/O.
    pub fn stage_upload(
        &self,
        upload: MapUpload,
        grid: OccupancyGrid,
    ) -> Result<StagedUpload<'_>, StoreError> {
        let id = self.fresh_id(&upload.name);
        let path = self.uploads_dir.join(format!("{id}.json"));
        // Streamed to the file: a large upload is not held a second time as JSON text.
        let file =
            stage_file(&path, |out| serde_json::to_writer(out, &upload).map_err(std::io::Error::from))?;
        let map = StoredMap {
            zones: self.zones_of(&id),
            id,
            name: upload.name,
            kind: MapKind::Uploaded,
            format: upload.source.format().into(),
            map: Arc::new(PlanningMap::new(grid)),
        };
        Ok(StagedUpload { store: self, file, map })
    }

    /// Deletes an uploaded map (its file first, then the entry). Blocking I/O.
    pub fn delete(&self, id: &str) -> Result<(), StoreError> {
        let map = self.get(id).ok_or_else(|| StoreError::NotFound(id.to_owned()))?;
        if map.kind == MapKind::Bundled {
            return Err(StoreError::ReadOnly(id.to_owned()));
        }
        let path = self.uploads_dir.join(format!("{id}.json"));
        match std::fs::remove_file(&path) {
            Ok(()) => sync_dir(&self.uploads_dir)?,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
            Err(source) => return Err(StoreError::Io { path, source }),
        }
        // The map is gone; its zones file must not come back with a later map of its id.
        if let Err(error) = map.zones.remove_file() {
            tracing::warn!(id, %error, "zones file of a deleted map left behind");
        }
        self.maps.write().unwrap_or_else(|e| e.into_inner()).remove(id);
        Ok(())
    }

    /// Whether a file can be created, written and removed in the uploads folder now (the
    /// readiness probe). Blocking I/O.
    pub fn check_writable(&self) -> Result<(), StoreError> {
        let probe = self.uploads_dir.join(".ready-probe.tmp");
        let result = std::fs::File::create(&probe)
            .and_then(|mut file| file.write_all(b"ok").and_then(|()| file.sync_all()))
            .map_err(|source| StoreError::Io { path: probe.clone(), source });
        let _ = std::fs::remove_file(&probe);
        result
    }

    /// An id not yet used: a slug of the name and a random-looking suffix.
    fn fresh_id(&self, name: &str) -> String {
        use std::hash::{BuildHasher, Hasher};
        let mut slug: String = name
            .chars()
            .map(|c| if c.is_ascii_alphanumeric() { c.to_ascii_lowercase() } else { '-' })
            .collect::<String>()
            .split('-')
            .filter(|s| !s.is_empty())
            .collect::<Vec<_>>()
            .join("-");
        slug.truncate(40);
        if slug.is_empty() {
            slug.push_str("map");
        }
        loop {
            let mut hasher = std::collections::hash_map::RandomState::new().build_hasher();
            hasher.write_u128(
                std::time::SystemTime::now()
                    .duration_since(std::time::UNIX_EPOCH)
                    .map(|d| d.as_nanos())
                    .unwrap_or(0),
            );
            let id = format!("{slug}-{:08x}", hasher.finish() as u32);
            if self.get(&id).is_none() && !self.uploads_dir.join(format!("{id}.json")).exists() {
                return id;
            }
        }
    }
}

/// An upload written and fsynced to its temporary file, not yet in place: what
/// [`MapStore::stage_upload`] returns. [`Self::commit`] renames it into place and makes it
/// visible; dropped without a commit, it removes the temporary file. (A crash, which runs
/// no destructor, leaves the temporary file for [`MapStore::open`] to remove.)
#[derive(Debug)]
#[must_use = "an upload is stored only once committed"]
pub struct StagedUpload<'a> {
    store: &'a MapStore,
    file: StagedFile,
    map: StoredMap,
}

impl StagedUpload<'_> {
    /// The id the upload gets once committed.
    pub fn id(&self) -> &str {
        &self.map.id
    }

    /// The temporary file holding it, in the uploads folder.
    pub fn temporary_path(&self) -> &Path {
        &self.file.tmp
    }

    /// Renames the temporary file into place, fsyncs the folder and makes the map visible.
    /// Blocking I/O.
    pub fn commit(self) -> Result<Arc<StoredMap>, StoreError> {
        let Self { store, file, map } = self;
        file.commit()?;
        Ok(store.insert(map))
    }
}

/// A file written in full to `<path>.tmp` and fsynced, to be renamed onto `path`.
#[derive(Debug)]
pub(super) struct StagedFile {
    tmp: PathBuf,
    path: PathBuf,
    committed: bool,
}

impl StagedFile {
    /// The rename and the fsync of the folder. A failed rename removes the temporary file.
    pub(super) fn commit(mut self) -> Result<(), StoreError> {
        std::fs::rename(&self.tmp, &self.path)
            .map_err(|source| StoreError::Io { path: self.path.clone(), source })?;
        self.committed = true;
        sync_dir(self.path.parent().unwrap_or(Path::new(".")))
    }
}

impl Drop for StagedFile {
    fn drop(&mut self) {
        if !self.committed {
            let _ = std::fs::remove_file(&self.tmp);
        }
    }
}

/// Writes the contents of `path` to a temporary file beside it and fsyncs it: the first
/// half of an atomic write. `write` writes the contents through a buffer.
pub(super) fn stage_file(
    path: &Path,
    write: impl FnOnce(&mut std::io::BufWriter<std::fs::File>) -> std::io::Result<()>,
) -> Result<StagedFile, StoreError> {
    let tmp = path.with_extension("json.tmp");
    // Any failure removes the temporary file (the `StagedFile`'s drop): a failed write
    // (disk full, say) must not leave its bytes behind to fill the disk for every later upload.
    let staged = StagedFile { tmp: tmp.clone(), path: path.to_path_buf(), committed: false };
    let fail = |source: std::io::Error| StoreError::Io { path: tmp.clone(), source };
    let mut out = std::io::BufWriter::new(std::fs::File::create(&tmp).map_err(fail)?);
    write(&mut out).and_then(|()| out.flush()).map_err(fail)?;
    let file = out.into_inner().map_err(|e| fail(e.into_error()))?;
    file.sync_all().map_err(fail)?;
    Ok(staged)
}

/// Writes `path` so that a crash leaves the old state or the new one, never a
/// torn file: temporary file, fsync, rename, fsync of the folder. `write` writes the
/// contents through a buffer.
#[cfg(test)]
fn write_atomically(
    path: &Path,
    write: impl FnOnce(&mut std::io::BufWriter<std::fs::File>) -> std::io::Result<()>,
) -> Result<(), StoreError> {
    stage_file(path, write)?.commit()
}

/// Removes the `*.tmp` files a crash left in `dir`.
fn remove_temporary_files(dir: &Path) {
    let Ok(entries) = std::fs::read_dir(dir) else { return };
    for path in entries.filter_map(|e| e.ok().map(|e| e.path())) {
        if path.extension().is_some_and(|e| e == "tmp") {
            tracing::warn!(file = %path.display(), "removing a half-written file");
            let _ = std::fs::remove_file(&path);
        }
    }
}

fn sync_dir(dir: &Path) -> Result<(), StoreError> {
    std::fs::File::open(dir)
        .and_then(|d| d.sync_all())
        .map_err(|source| StoreError::Io { path: dir.to_path_buf(), source })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_failed_write_leaves_no_temporary_file() {
        let dir = std::env::temp_dir().join(format!("fusion-nav-store-{}", std::process::id()));
        // The target is a non-empty folder, so the final rename fails after the temporary
        // file was written in full.
        let target = dir.join("m.json");
        std::fs::create_dir_all(target.join("inside")).unwrap();
        let error = write_atomically(&target, |out| out.write_all(b"{}")).unwrap_err();
        assert!(matches!(error, StoreError::Io { .. }), "{error}");
        assert!(!dir.join("m.json.tmp").exists(), "the temporary file is removed");
        // And when the write itself fails half-way (as on a full disk).
        let half = dir.join("h.json");
        let error = write_atomically(&half, |out| {
            out.write_all(&[b'x'; 10_000])?;
            Err(std::io::Error::other("no space left"))
        })
        .unwrap_err();
        assert!(error.to_string().contains("no space left"), "{error}");
        assert!(!dir.join("h.json.tmp").exists() && !half.exists(), "nothing is left behind");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
