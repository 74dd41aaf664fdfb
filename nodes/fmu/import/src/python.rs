//! FMUs made with pythonfmu (PyPI) embed a Python interpreter: their binary
//! leaves the `Py*` symbols undefined, for the host to provide. railcosim is
//! not linked to libpython, so before such an FMU is loaded, libpython is
//! loaded into the process with RTLD_GLOBAL (once, for the process's life:
//! an interpreter cannot be unloaded). Without it loading fails with
//! "undefined symbol: _Py_NoneStruct".

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

/// pythonfmu puts the name of the model's module here.
const MARKER: &str = "resources/slavemodule.txt";

/// Whether the FMU unpacked in `dir` is a pythonfmu FMU.
pub fn is_python_fmu(dir: &Path) -> bool {
    dir.join(MARKER).is_file()
}

/// The libpython to load: $RAILCOSIM_LIBPYTHON, else the one of
/// $RAILCOSIM_PYTHON (default python3), as its sysconfig says.
fn find() -> Result<PathBuf, String> {
    if let Some(p) = std::env::var_os("RAILCOSIM_LIBPYTHON") {
        return Ok(PathBuf::from(p));
    }
    let python = std::env::var("RAILCOSIM_PYTHON").unwrap_or_else(|_| "python3".into());
    let o = std::process::Command::new(&python)
        .args([
            "-c",
            // Where its shared libpython may be: LDLIBRARY (a dev symlink
            // on Debian), INSTSONAME, also under the multiarch directory.
            "import os, sysconfig as s\nv = lambda k: s.get_config_var(k) or ''\nfor d in (v('LIBDIR'), os.path.join(v('LIBDIR'), v('MULTIARCH'))):\n    for n in (v('LDLIBRARY'), v('INSTSONAME')):\n        print(os.path.join(d, n))",
        ])
        .stderr(std::process::Stdio::null())
        .output()
        .map_err(|e| format!("asking {python} where its libpython is: {e}"))?;
    let text = String::from_utf8_lossy(&o.stdout);
    let candidates: Vec<PathBuf> = text.lines().map(PathBuf::from).collect();
    candidates
        .iter()
        .find(|p| o.status.success() && p.extension().is_some() && p.is_file())
        .cloned()
        .ok_or_else(|| {
            format!(
                "{python} names no shared libpython that exists ({}): set RAILCOSIM_LIBPYTHON to the libpython3.X.so of the Python that has pythonfmu",
                candidates
                    .iter()
                    .map(|p| p.display().to_string())
                    .collect::<Vec<_>>()
                    .join(", ")
            )
        })
}

/// Load libpython globally, once; what was loaded, or why not.
pub fn ensure_loaded() -> Result<&'static Path, String> {
    static LOADED: OnceLock<Result<PathBuf, String>> = OnceLock::new();
    LOADED
        .get_or_init(|| {
            let path = find()?;
            // SAFETY: loading a shared library runs its initialisers;
            // libpython's only set up its allocator and types.
            let lib = unsafe {
                libloading::os::unix::Library::open(
                    Some(&path),
                    libloading::os::unix::RTLD_NOW | libloading::os::unix::RTLD_GLOBAL,
                )
            }
            .map_err(|e| format!("loading {}: {e}", path.display()))?;
            // Never unloaded: the FMU's interpreter lives in it.
            std::mem::forget(lib);
            Ok(path)
        })
        .as_deref()
        .map_err(Clone::clone)
}
