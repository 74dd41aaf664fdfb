//! Helpers shared by the process-level tests.
#![allow(dead_code)]

use std::path::PathBuf;

/// A fresh scratch directory for one test (this test process's pid keeps
/// parallel test binaries apart).
pub fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("railcosim-test-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// A process's output as text.
pub fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}
