//! The binary refuses bad input with exit 2 and the flag's name. (Also
//! makes `cargo test` build the binary, which the process tests in tests/
//! start beside `railcosim`.)

#[test]
fn bad_arguments_exit_2_naming_the_flag() {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_comfort-monitor"))
        .args(["--dt", "0"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains("--dt 0: must be a finite number > 0 s"),
        "{err}"
    );
}

#[test]
fn without_a_master_it_gives_up_at_its_start_up_timeout() {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_comfort-monitor"))
        .args(["--run-id", "nobody-here", "--dt", "4e-4"])
        .args(["--listen", "tcp/127.0.0.1:0", "--startup-timeout-s", "1"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(
        err.contains("timed out after 1 s waiting for the track-bridge node to join"),
        "{err}"
    );
}
