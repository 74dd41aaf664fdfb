//! The template's binary, built by `cargo test --workspace` with the test
//! build's features (an integration test makes cargo build its package's
//! binaries): tests/external.rs runs it without a `cargo build` of its own,
//! which resolved other features and rebuilt the zenoh stack.

#[test]
fn the_binary_is_built_and_answers_help() {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_rust-vehicle"))
        .arg("--help")
        .output()
        .expect("rust-vehicle runs");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(String::from_utf8_lossy(&out.stdout).contains("--run-id"));
}
