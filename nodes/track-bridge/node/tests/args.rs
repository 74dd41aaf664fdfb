//! The binary refuses bad input with exit 2 and the flag's name. (Also
//! makes `cargo test` build the binary, which the process tests in tests/
//! start beside `railcosim`.)

#[test]
fn bad_arguments_exit_2_naming_the_flag() {
    let run = |args: &[&str]| {
        let out = std::process::Command::new(env!("CARGO_BIN_EXE_track-bridge-node"))
            .args(args)
            .output()
            .unwrap();
        (
            out.status.code(),
            String::from_utf8_lossy(&out.stderr).into_owned(),
        )
    };
    let (code, err) = run(&["--startup-timeout-s=-1"]);
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("--startup-timeout-s -1"), "{err}");
    let (code, err) = run(&["--listen", "udp/1.2.3.4"]);
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("bad endpoint `udp/1.2.3.4`"), "{err}");
}
