//! Integration tests, in one binary to keep link times down.

mod assets;
mod bad_input;
mod cli;
mod common;
mod meshes;
mod scene_urdf;
mod shell;
mod springs;
