//! Uploaded maps survive a restart; half-written or corrupt files do not stop the server.

use serde_json::Value;

use crate::helpers::{room_plan, spawn_with};
use fusion_nav::map::OccupancyGrid;
use fusion_nav::service::Config;
use fusion_nav::service::store::MapStore;
use fusion_nav::wire::MapUpload;

#[tokio::test]
async fn uploads_are_there_after_a_restart() {
    let config = Config::for_tests();
    let app = spawn_with(config.clone()).await;
    let id = app.upload_room().await;
    let before: Value =
        app.http.get(app.url(&format!("/v1/maps/{id}"))).send().await.unwrap().json().await.unwrap();
    app.stop().await;

    let app = spawn_with(config.clone()).await;
    let after = app.http.get(app.url(&format!("/v1/maps/{id}"))).send().await.unwrap();
    assert_eq!(after.status(), 200);
    assert_eq!(after.json::<Value>().await.unwrap(), before);
    assert_eq!(app.plan(&room_plan(&id)).await.status(), 200);
    // A deleted upload stays deleted.
    assert_eq!(app.http.delete(app.url(&format!("/v1/maps/{id}"))).send().await.unwrap().status(), 204);
    app.stop().await;
    let app = spawn_with(config).await;
    assert_eq!(app.http.get(app.url(&format!("/v1/maps/{id}"))).send().await.unwrap().status(), 404);
}

#[tokio::test]
async fn half_written_and_corrupt_uploads_are_skipped() {
    let config = Config::for_tests();
    let app = spawn_with(config.clone()).await;
    let id = app.upload_room().await;
    app.stop().await;
    let dir = config.data_dir.join("maps");
    // What a kill -9 in the middle of an upload leaves: a temporary file.
    std::fs::write(dir.join("torn-0001.json.tmp"), b"{\"name\": \"torn\", \"form").unwrap();
    // And a file that is not an upload at all.
    std::fs::write(dir.join("garbage-0002.json"), b"not json").unwrap();

    let app = spawn_with(config).await;
    let list: Value = app.http.get(app.url("/v1/maps")).send().await.unwrap().json().await.unwrap();
    let ids: Vec<&str> = list["maps"].as_array().unwrap().iter().filter_map(|m| m["id"].as_str()).collect();
    assert!(ids.contains(&id.as_str()), "{ids:?}");
    assert!(!ids.iter().any(|i| i.starts_with("torn") || i.starts_with("garbage")), "{ids:?}");
    assert!(!dir.join("torn-0001.json.tmp").exists(), "the temporary file is removed");
}

/// A folder under the system temp dir, removed when dropped (also when the test fails).
struct ScratchDir(std::path::PathBuf);

impl ScratchDir {
    fn new(name: &str) -> Self {
        let dir = std::env::temp_dir().join(format!("fusion-nav-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        Self(dir)
    }
}

impl Drop for ScratchDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// The room fixture as a decoded upload named `name`.
fn room(name: &str) -> (MapUpload, OccupancyGrid) {
    let mut body = crate::helpers::room_upload();
    body["name"] = name.into();
    let upload = MapUpload::from_json(body.to_string().as_bytes()).unwrap();
    let grid = upload.source.decode("room", usize::MAX).unwrap();
    (upload, grid)
}

/// The names of the files in `dir`, sorted.
fn files_in(dir: &std::path::Path) -> Vec<String> {
    let mut names: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    names
}

/// A crash (no destructor runs: `mem::forget`) after an upload's temporary file was written
/// in full, and one half-way through writing it: at the next start the earlier upload is
/// there byte for byte, neither new upload is, and nothing but the earlier upload's file
/// is left in the folder. A store that wrote the upload straight to its final file would
/// leave a complete map that was never acknowledged, or a torn one.
#[test]
fn a_crash_between_write_and_rename_leaves_the_old_maps_and_no_trace_of_the_new_one() {
    let scratch = ScratchDir::new("store-crash");
    let (bundled, data) = (scratch.0.join("bundled"), scratch.0.join("data"));
    let uploads = data.join("maps");
    let store = MapStore::open(&bundled, &data).unwrap();
    let (upload, old_grid) = room("old");
    let old = store.add_upload(upload, old_grid.clone()).unwrap();
    let old_file = format!("{}.json", old.id);
    let old_bytes = std::fs::read(uploads.join(&old_file)).unwrap();

    // Written in full and fsynced, then the crash, before the rename.
    let (upload, new_grid) = room("new");
    let staged = store.stage_upload(upload, new_grid.clone()).unwrap();
    let new_id = staged.id().to_owned();
    let tmp = staged.temporary_path().to_owned();
    assert_eq!(tmp.parent(), Some(uploads.as_path()), "the temporary file is beside its final place");
    assert_ne!(tmp, uploads.join(format!("{new_id}.json")));
    let written: Value = serde_json::from_slice(&std::fs::read(&tmp).unwrap()).unwrap();
    assert_eq!(written["name"], "new", "the temporary file holds the whole upload");
    assert!(store.get(&new_id).is_none(), "a staged upload is not visible");
    std::mem::forget(staged);

    // The crash half-way through writing another one.
    let (upload, grid) = room("torn");
    let staged = store.stage_upload(upload, grid).unwrap();
    let (torn_id, torn_tmp) = (staged.id().to_owned(), staged.temporary_path().to_owned());
    let len = std::fs::metadata(&torn_tmp).unwrap().len();
    std::fs::OpenOptions::new().write(true).open(&torn_tmp).unwrap().set_len(len / 2).unwrap();
    std::mem::forget(staged);
    assert_eq!(files_in(&uploads).len(), 3, "{:?}", files_in(&uploads));
    drop(store);

    let reopened = MapStore::open(&bundled, &data).unwrap();
    let ids: Vec<String> = reopened.list().iter().map(|m| m.id.clone()).collect();
    assert_eq!(ids, vec![old.id.clone()]);
    assert!(reopened.get(&new_id).is_none() && reopened.get(&torn_id).is_none());
    assert_eq!(reopened.get(&old.id).unwrap().map.grid(), &old_grid, "the old map is intact");
    assert_eq!(files_in(&uploads), vec![old_file.clone()], "the temporary files are removed at start");
    assert_eq!(std::fs::read(uploads.join(&old_file)).unwrap(), old_bytes);

    // The same upload committed this time is there after the next start; one dropped
    // before its commit (an error, not a crash) leaves nothing.
    let (upload, grid) = room("new");
    let dropped = reopened.stage_upload(upload, grid).unwrap();
    let dropped_tmp = dropped.temporary_path().to_owned();
    drop(dropped);
    assert!(!dropped_tmp.exists(), "a staged upload dropped uncommitted removes its file");
    let (upload, _) = room("new");
    let committed = reopened.stage_upload(upload, new_grid.clone()).unwrap().commit().unwrap();
    drop(reopened);
    let again = MapStore::open(&bundled, &data).unwrap();
    assert_eq!(again.get(&committed.id).unwrap().map.grid(), &new_grid);
    assert_eq!(again.list().len(), 2);
}
