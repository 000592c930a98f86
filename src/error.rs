//! The top-level error type: one variant per stage, each wrapping that stage's
//! own typed error. Every message names the file, link or line involved.

use std::path::PathBuf;

use crate::{
    config::ConfigError, fracture::FractureError, mesh::MeshError, rigid::RigidError, scene::SceneError,
    shell::ShellError, springs::SpringError,
};

/// Any error `shatter` reports to a user.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// Configuration or materials file problem.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// Scene description (URDF, URIs, joint tree, mesh files) problem.
    #[error(transparent)]
    Scene(#[from] SceneError),
    /// Mesh content problem (non-finite coordinates, nothing left after cleaning, ...).
    #[error(transparent)]
    Mesh(#[from] MeshError),
    /// Thick-shell construction refused its input or parameters.
    #[error(transparent)]
    Shell(#[from] ShellError),
    /// The spring model refused its input, or its state became non-finite.
    #[error(transparent)]
    Springs(#[from] SpringError),
    /// The fracture stage refused its input, or an invariant broke.
    #[error(transparent)]
    Fracture(#[from] FractureError),
    /// The rigid-body stage refused its input or parameters, or froze a
    /// non-finite body.
    #[error(transparent)]
    Rigid(#[from] RigidError),
    /// The renderer refused its camera or options.
    #[error(transparent)]
    Render(#[from] crate::render::RenderError),
    /// The ROS 2 node could not start or run.
    #[error(transparent)]
    Ros(#[from] crate::ros::RosError),
    /// An MCAP bag could not be read or written.
    #[error(transparent)]
    Bag(#[from] crate::bag::BagError),
    /// An experiment script does not parse or validate.
    #[error("{}: {source}", path.display())]
    Script {
        /// The script file.
        path: PathBuf,
        /// What is wrong, and on which line.
        source: crate::script::ScriptError,
    },
    /// Writing an output file failed.
    #[error("cannot write {}: {source}", path.display())]
    Output {
        /// The file that could not be written.
        path: PathBuf,
        /// The underlying I/O error.
        source: std::io::Error,
    },
    /// A command-line value that makes no sense.
    #[error("{0}")]
    Usage(String),
    /// A bug or an environment failure, not the user's input.
    #[error("internal error: {0}")]
    Internal(String),
    /// A stop was asked for (Ctrl-C, SIGTERM) during a hit's spring window:
    /// the window was abandoned and the object left intact, without the hit.
    #[error("interrupted: the spring window of '{object}' stopped after {simulated_s:.3e} s simulated; the object is left intact, without the hit")]
    Interrupted {
        /// The object hit.
        object: String,
        /// Simulated time of the window run until the stop, s.
        simulated_s: f64,
    },
}

impl Error {
    /// Process exit code for this error: 2 for bad input, 1 for internal
    /// failures, 130 for an interrupted run.
    pub fn exit_code(&self) -> i32 {
        match self {
            Error::Config(_) | Error::Scene(_) | Error::Mesh(_) | Error::Shell(_) => 2,
            Error::Springs(SpringError::Model(_) | SpringError::Input(_)) => 2,
            Error::Fracture(FractureError::Input(_)) => 2,
            Error::Rigid(RigidError::Params(_) | RigidError::Mass { .. } | RigidError::Static { .. }) => 2,
            Error::Rigid(RigidError::NonFinite { .. }) => 1,
            Error::Ros(
                crate::ros::RosError::DomainId(_)
                | crate::ros::RosError::Args(_)
                | crate::ros::RosError::Param(_),
            ) => 2,
            Error::Render(_) => 2,
            Error::Ros(_) => 1,
            Error::Bag(e) => {
                if e.is_bad_input() {
                    2
                } else {
                    1
                }
            }
            Error::Script { .. } | Error::Usage(_) => 2,
            Error::Springs(SpringError::NonFinite { .. })
            | Error::Fracture(FractureError::Invariant { .. })
            | Error::Output { .. }
            | Error::Internal(_) => 1,
            // 128 + SIGINT, as a shell reports a process stopped by Ctrl-C.
            Error::Interrupted { .. } => 130,
        }
    }
}

/// Result with the crate's [`Error`].
pub type Result<T, E = Error> = std::result::Result<T, E>;
