//! `shatter shell`: build the thick shell of a mesh and write S and S'.

use std::path::{Path, PathBuf};

use serde::Serialize;

use crate::{
    app::output,
    config::Config,
    mesh, scene,
    shell::{self, ShellParams, ShellStats},
    Error,
};

/// What `shell` wrote and measured.
#[derive(Debug, Clone, Serialize)]
pub struct ShellReport {
    /// Input file.
    pub input: String,
    /// Vertices and triangles of the cleaned mesh.
    pub vertices: usize,
    /// Triangles of the cleaned mesh.
    pub triangles: usize,
    /// Files written: outer, inner.
    pub files: Vec<PathBuf>,
    /// Shell statistics.
    pub stats: ShellStats,
}

/// Loads the mesh at `path`, cleans it, builds its shell with `params`,
/// writes `PREFIX_outer.obj` and `PREFIX_inner.obj` (same vertex and triangle
/// order: vertex i of one is paired with vertex i of the other).
pub fn run(
    path: &Path,
    params: &ShellParams,
    prefix: &Path,
    config: &Config,
    progress: bool,
) -> Result<ShellReport, Error> {
    let s = scene::load(path, config)?;
    let link = s.breakables().next().ok_or_else(|| {
        Error::Internal(format!("{}: no breakable object to build a shell for", path.display()))
    })?;
    let prepared = mesh::prepare(&format!("link '{}'", link.name), &link.mesh, &config.mesh)?;
    let bar = output::spinner(progress, "building shell");
    let shell = shell::build_with_progress(&prepared.mesh, params, &mut |round, active| {
        bar.set_message(format!("shell: round {round}, {active} vertices moving"));
        bar.tick();
    })?;
    bar.finish_and_clear();
    let header = |which: &str| {
        format!(
            "{which} surface of the thick shell of {} (epsilon {} m, {} propagation)\nVertex i here pairs with vertex i of the other surface.",
            path.display(),
            shell.stats.thickness,
            shell.stats.algorithm
        )
    };
    let outer = PathBuf::from(format!("{}_outer.obj", prefix.display()));
    let inner = PathBuf::from(format!("{}_inner.obj", prefix.display()));
    output::write_atomic(&outer, output::obj_text(&shell.outer, &header("outer (S)")).as_bytes())?;
    output::write_atomic(&inner, output::obj_text(&shell.inner_mesh(), &header("inner (S')")).as_bytes())?;
    Ok(ShellReport {
        input: path.display().to_string(),
        vertices: shell.outer.vertex_count(),
        triangles: shell.outer.triangle_count(),
        files: vec![outer, inner],
        stats: shell.stats,
    })
}
