//! Integration tests, in one binary to keep link times down.

mod assets;
mod bad_input;
mod bag;
mod cli;
mod common;
mod fracture;
mod meshes;
mod msgs;
mod readme;
mod region;
mod render;
mod rigid;
mod ros;
mod scene_urdf;
mod session;
mod shell;
mod shell_cache;
mod springs;
mod world;
