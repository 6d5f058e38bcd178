//! Fuzzes robot sessions' messages: parse, validate as the server does, drive a navigator
//! step (the body is `fuzz/ws_messages_driver.rs`, which the corpus replay test runs too).

#![no_main]

use libfuzzer_sys::fuzz_target;

include!("../ws_messages_driver.rs");

fuzz_target!(|data: &[u8]| {
    let maps = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../maps");
    drive_ws_messages(data, &maps);
});
