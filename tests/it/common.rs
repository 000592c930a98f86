//! Helpers shared by the integration tests.

use std::{
    path::{Path, PathBuf},
    process::{Command, Output},
};

/// tests/data.
pub fn data(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data").join(name)
}

/// The shell cache of the tests that run the binary: under target/tmp,
/// never the user's ~/.cache (shared by those tests; their results are the
/// same with and without it).
pub fn test_cache_dir() -> PathBuf {
    Path::new(env!("CARGO_TARGET_TMPDIR")).join("shell-cache")
}

/// The `shatter` binary, with no ROS search paths from the environment and
/// its shell cache in [`test_cache_dir`].
pub fn shatter() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_shatter"));
    c.env_remove("AMENT_PREFIX_PATH").env_remove("ROS_PACKAGE_PATH").env_remove("RUST_LOG");
    c.env("SHATTER_CACHE_DIR", test_cache_dir());
    c
}

/// Runs and returns (exit code, stdout, stderr).
pub fn run(mut c: Command) -> (i32, String, String) {
    let Output { status, stdout, stderr } = c.output().expect("run shatter");
    (
        status.code().unwrap_or(-1),
        String::from_utf8_lossy(&stdout).into_owned(),
        String::from_utf8_lossy(&stderr).into_owned(),
    )
}

/// Writes the experiment script `yaml` into `dir` and turns it into an
/// input bag with `shatter impacts`; the bag's path.
pub fn script_bag(dir: &Path, yaml: &str) -> PathBuf {
    let script = dir.join("script.yaml");
    std::fs::write(&script, yaml).expect("write the script");
    let bag = dir.join("in.mcap");
    let mut c = shatter();
    c.args(["impacts", script.to_str().unwrap(), "--out", bag.to_str().unwrap()]);
    let (code, _, err) = run(c);
    assert_eq!(code, 0, "shatter impacts: {err}");
    bag
}

/// A binary STL of `tris` (each three corners).
pub fn binary_stl(tris: &[[[f32; 3]; 3]]) -> Vec<u8> {
    let mut b = vec![b' '; 80];
    b.extend_from_slice(&(tris.len() as u32).to_le_bytes());
    for t in tris {
        b.extend_from_slice(&[0u8; 12]);
        for p in t {
            for c in p {
                b.extend_from_slice(&c.to_le_bytes());
            }
        }
        b.extend_from_slice(&[0u8; 2]);
    }
    b
}

/// A closed unit tetrahedron (outward) as triangle corners.
pub fn tetra() -> Vec<[[f32; 3]; 3]> {
    let v = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    [[0, 2, 1], [0, 1, 3], [1, 2, 3], [2, 0, 3]].iter().map(|f| [v[f[0]], v[f[1]], v[f[2]]]).collect()
}
