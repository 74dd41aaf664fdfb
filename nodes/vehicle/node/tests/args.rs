//! The binary refuses bad input with exit 2 and the flag's name. (Also
//! makes `cargo test` build the binary, which the process tests in tests/
//! start beside `railcosim`.)

#[test]
fn bad_arguments_exit_2_naming_the_flag() {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_vehicle-node"))
        .args(["--cars", "3-1"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("3-1"), "{err}");
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_vehicle-node"))
        .args(["--run-id", "bad id"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("bad run id `bad id`"), "{err}");
}
