//! Replays the `ws_messages` fuzz corpus (`fuzz/corpus/ws_messages/`) through the fuzz
//! target's own body, so every input the fuzzer kept stays a regression test on stable.

include!("../fuzz/ws_messages_driver.rs");

#[test]
fn the_ws_messages_corpus_replays_without_a_panic() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let corpus = root.join("fuzz/corpus/ws_messages");
    let mut replayed = 0;
    for entry in std::fs::read_dir(&corpus).expect("the corpus folder") {
        let path = entry.expect("a corpus entry").path();
        let data = std::fs::read(&path).expect("a corpus file");
        drive_ws_messages(&data, &root.join("maps"));
        replayed += 1;
    }
    assert!(replayed > 0, "no corpus file in {}", corpus.display());
}
