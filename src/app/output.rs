//! Writing output files atomically: to a temporary file beside the target,
//! then renamed, so that a failure never leaves a half-written file.

use std::{
    io::Write,
    path::{Path, PathBuf},
};

use crate::{mesh::TriMesh, Error};

fn out_err(path: &Path, source: std::io::Error) -> Error {
    Error::Output { path: path.to_path_buf(), source }
}

/// Creates directory `dir` and its parents (an error names it).
pub fn ensure_dir(dir: &Path) -> Result<(), Error> {
    std::fs::create_dir_all(dir).map_err(|e| out_err(dir, e))
}

/// Writes `bytes` to `path` atomically, creating parent directories.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), Error> {
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => PathBuf::from("."),
    };
    std::fs::create_dir_all(&dir).map_err(|e| out_err(&dir, e))?;
    let mut builder = tempfile::Builder::new();
    builder.prefix(".shatter-tmp");
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        builder.permissions(std::fs::Permissions::from_mode(0o644));
    }
    let mut tmp = builder.tempfile_in(&dir).map_err(|e| out_err(path, e))?;
    tmp.write_all(bytes).map_err(|e| out_err(path, e))?;
    tmp.as_file().sync_all().map_err(|e| out_err(path, e))?;
    tmp.persist(path).map_err(|e| out_err(path, e.error))?;
    Ok(())
}

/// Wavefront OBJ text of `mesh`: vertex order and triangle order as stored,
/// coordinates with 17 significant digits (round-trips `f64` exactly).
pub fn obj_text(mesh: &TriMesh, header: &str) -> String {
    let mut s = String::with_capacity(mesh.positions.len() * 60 + mesh.triangles.len() * 24);
    for line in header.lines() {
        s.push_str("# ");
        s.push_str(line);
        s.push('\n');
    }
    for p in &mesh.positions {
        s.push_str(&format!("v {:e} {:e} {:e}\n", p.x, p.y, p.z));
    }
    for t in &mesh.triangles {
        s.push_str(&format!("f {} {} {}\n", t[0] + 1, t[1] + 1, t[2] + 1));
    }
    s
}

/// A spinner on stderr when `show` (a terminal), else a hidden bar.
pub fn spinner(show: bool, msg: &str) -> indicatif::ProgressBar {
    let bar = if show { indicatif::ProgressBar::new_spinner() } else { indicatif::ProgressBar::hidden() };
    bar.set_message(msg.to_string());
    bar
}

/// A bar of `len` units on stderr when `show` (a terminal), else a hidden one.
pub fn bar(show: bool, len: u64, msg: &str) -> indicatif::ProgressBar {
    let bar = if show { indicatif::ProgressBar::new(len) } else { indicatif::ProgressBar::hidden() };
    if let Ok(style) = indicatif::ProgressStyle::with_template("{msg} {bar:30} {pos}/{len}") {
        bar.set_style(style);
    }
    bar.set_message(msg.to_string());
    bar
}
