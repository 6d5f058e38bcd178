//! The documentation's examples are what the binary prints now: every `console` block of
//! README.md and docs/benchmarks.md is run (`$ fusion-nav ...` with the built binary, `$ curl
//! ...` against a server this test starts) and its output compared, and every WebSocket
//! transcript (a `text` block of `>` and `<` lines) is replayed over a real socket.
//!
//! In an expected output `...` stands for text that varies (times, ids, long arrays): the
//! pieces between the elisions must appear in order, the first at the start and the last at
//! the end.

use std::path::{Path, PathBuf};
use std::process::Command;

use futures_util::{SinkExt, StreamExt};
use tokio_tungstenite::tungstenite::Message;

use fusion_nav::service::{self, AppState, Config};

const DOCUMENTS: [&str; 2] = ["README.md", "docs/benchmarks.md"];

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// One fenced block: its info string and its lines.
struct Block {
    document: &'static str,
    line: usize,
    info: String,
    lines: Vec<String>,
}

fn blocks(document: &'static str) -> Vec<Block> {
    let text = std::fs::read_to_string(root().join(document)).expect("the document exists");
    let mut blocks = Vec::new();
    let mut open: Option<Block> = None;
    for (i, line) in text.lines().enumerate() {
        match (&mut open, line.strip_prefix("```")) {
            (None, Some(info)) => {
                open = Some(Block { document, line: i + 1, info: info.trim().to_owned(), lines: Vec::new() })
            }
            (Some(_), Some(_)) => blocks.extend(open.take()),
            (Some(block), None) => block.lines.push(line.to_owned()),
            (None, None) => {}
        }
    }
    blocks
}

/// Whether `actual` matches `expected`, where `...` in `expected` elides any text.
fn elided_match(expected: &str, actual: &str) -> bool {
    let pieces: Vec<&str> = expected.split("...").collect();
    let (first, rest) = pieces.split_first().expect("split gives one piece at least");
    let Some(mut remaining) = actual.strip_prefix(first) else { return false };
    let Some((last, middle)) = rest.split_last() else { return remaining.is_empty() };
    for piece in middle {
        match remaining.find(piece) {
            Some(at) => remaining = &remaining[at + piece.len()..],
            None => return false,
        }
    }
    remaining.ends_with(last)
}

/// Splits a command line into words: spaces separate, single and double quotes group.
fn words(line: &str) -> Vec<String> {
    let mut words = Vec::new();
    let mut word = String::new();
    let mut quote = None;
    let mut started = false;
    for c in line.chars() {
        match (quote, c) {
            (None, '\'' | '"') => {
                quote = Some(c);
                started = true;
            }
            (Some(q), c) if c == q => quote = None,
            (None, ' ') => {
                if started {
                    words.push(std::mem::take(&mut word));
                    started = false;
                }
            }
            (_, c) => {
                word.push(c);
                started = true;
            }
        }
    }
    if started {
        words.push(word);
    }
    words
}

/// Runs one documented command and returns what it printed (stdout, then stderr).
fn run(command: &str, server: &str) -> String {
    let output = if let Some(args) = command.strip_prefix("fusion-nav ") {
        Command::new(env!("CARGO_BIN_EXE_fusion-nav")).args(words(args)).current_dir(root()).output()
    } else if command.starts_with("curl ") {
        let command = command.replace("127.0.0.1:8080", server);
        Command::new("sh").arg("-c").arg(command).current_dir(root()).output()
    } else {
        panic!("a documented console command must start with `fusion-nav` or `curl`: {command}");
    }
    .expect("the command runs (is curl installed?)");
    let mut text = String::from_utf8_lossy(&output.stdout).into_owned();
    text.push_str(&String::from_utf8_lossy(&output.stderr));
    text
}

/// The commands of a console block, each with its expected output.
fn commands(block: &Block) -> Vec<(String, String)> {
    let mut commands: Vec<(String, String)> = Vec::new();
    for line in &block.lines {
        if let Some(command) = line.strip_prefix("$ ") {
            commands.push((command.to_owned(), String::new()));
        } else if let Some((_, expected)) = commands.last_mut() {
            expected.push_str(line);
            expected.push('\n');
        }
    }
    commands
}

async fn replay(block: &Block, server: &str) {
    let (mut socket, _) =
        tokio_tungstenite::connect_async(format!("ws://{server}/v1/sessions/ws")).await.expect("connects");
    for line in &block.lines {
        if let Some(sent) = line.strip_prefix("> ") {
            socket.send(Message::Text(sent.to_owned().into())).await.expect("sends");
        } else if let Some(expected) = line.strip_prefix("< ") {
            let received = loop {
                let message = tokio::time::timeout(std::time::Duration::from_secs(30), socket.next())
                    .await
                    .expect("a reply in time")
                    .expect("the socket is open")
                    .expect("a message");
                if let Message::Text(text) = message {
                    break text.to_string();
                }
            };
            assert!(
                elided_match(expected, &received),
                "{}:{}: the service answered\n{received}\nwhere the document shows\n{expected}",
                block.document,
                block.line
            );
        }
    }
}

#[tokio::test]
async fn every_documented_output_is_what_the_binary_prints() {
    let server = service::start(AppState::new(Config::for_tests()).expect("state")).await.expect("starts");
    let address = server.addr().to_string();
    let mut checked = 0;
    for document in DOCUMENTS {
        for block in blocks(document) {
            let transcript = block.info == "text" && block.lines.iter().any(|l| l.starts_with("> "));
            if transcript {
                replay(&block, &address).await;
                checked += 1;
            }
            if block.info != "console" {
                continue;
            }
            for (command, expected) in commands(&block) {
                let address = address.clone();
                let shown = command.clone();
                let actual = tokio::task::spawn_blocking(move || run(&shown, &address)).await.expect("runs");
                assert!(
                    elided_match(expected.trim_end(), actual.trim_end()),
                    "{}:{}: `{command}` printed\n{actual}\nwhere the document shows\n{expected}",
                    block.document,
                    block.line
                );
                checked += 1;
            }
        }
    }
    // The README's plan, failure, simulation, curl and WebSocket examples and the paper table.
    assert!(checked >= 6, "only {checked} examples found");
    server.shutdown();
    let data_dir = server.state().config.data_dir.clone();
    server.stopped().await.expect("stops");
    let _ = std::fs::remove_dir_all(data_dir);
}

#[test]
fn elisions_match_what_varies_and_nothing_else() {
    assert!(elided_match("search: 541 expanded, ... ms", "search: 541 expanded, 0.081 ms"));
    assert!(elided_match("a...c...e", "abcde"));
    assert!(elided_match("exact", "exact"));
    assert!(!elided_match("exact", "exact and more"));
    assert!(!elided_match("search: 541 expanded, ... ms", "search: 542 expanded, 0.081 ms"));
    assert!(!elided_match("a...c...e", "aecb"));
    assert!(elided_match("{\"points\":[[2.0,1.0],...", "{\"points\":[[2.0,1.0],[2.1,1.0]]}"));
}

#[test]
fn command_lines_split_like_a_shell() {
    assert_eq!(words("plan --map maps/a.json --start=1,2"), ["plan", "--map", "maps/a.json", "--start=1,2"]);
    assert_eq!(words("a 'b c' \"d e\"  f"), ["a", "b c", "d e", "f"]);
    assert!(Path::new(env!("CARGO_BIN_EXE_fusion-nav")).exists());
}
