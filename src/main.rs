//! The `shatter` command line.

use std::{io::IsTerminal, path::PathBuf, process::ExitCode};

use clap::{Args, Parser, Subcommand};
use shatter::{
    app::{self, GlobalOptions},
    Error,
};

/// Breakable objects for ROS 2: thick shells, mass-spring fracture, rigid fragments.
#[derive(Debug, Parser)]
#[command(name = "shatter", version, about, long_about = None)]
struct Cli {
    #[command(flatten)]
    global: Global,
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Args)]
struct Global {
    /// More log output (-v info, -vv debug, -vvv trace). RUST_LOG overrides.
    #[arg(short, long, global = true, action = clap::ArgAction::Count)]
    verbose: u8,
    /// Only errors.
    #[arg(short, long, global = true, conflicts_with = "verbose")]
    quiet: bool,
    /// Configuration file (YAML; keys as in config/shatter.yaml). Default: built-in.
    #[arg(long, global = true, value_name = "FILE")]
    config: Option<PathBuf>,
    /// Map a ROS package to a directory for package:// URIs (repeatable).
    #[arg(long = "package", global = true, value_name = "PKG=DIR", value_parser = parse_package)]
    packages: Vec<(String, PathBuf)>,
    /// Skip links whose meshes cannot be found or read, with a warning.
    #[arg(long, global = true)]
    skip_missing: bool,
}

fn parse_package(s: &str) -> Result<(String, PathBuf), String> {
    match s.split_once('=') {
        Some((k, v)) if !k.is_empty() && !v.is_empty() => Ok((k.to_string(), PathBuf::from(v))),
        _ => Err(format!("expected PKG=DIR, got '{s}'")),
    }
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Run the main job on the bundled default scene (table, vase, glass, tile, box).
    Demo {
        /// Output directory.
        #[arg(long, default_value = "demo_out")]
        out: PathBuf,
    },
    /// Show a scene (URDF or mesh file): links, poses, visuals, cleaned-mesh reports.
    Inspect {
        /// A URDF (.urdf, .xml) or a mesh (.stl, .obj, .dae).
        scene: PathBuf,
        /// Print JSON instead of text.
        #[arg(long)]
        json: bool,
    },
    /// Build the thick shell of a mesh; write PREFIX_outer.obj and PREFIX_inner.obj.
    Shell {
        /// A mesh file (.stl, .obj, .dae).
        mesh: PathBuf,
        /// Thickness epsilon, m (or a fraction of the bounding-box diagonal with --relative).
        #[arg(long)]
        thickness: f64,
        /// Read --thickness as a fraction of the bounding-box diagonal.
        #[arg(long)]
        relative: bool,
        /// Propagation algorithm.
        #[arg(long, value_enum, default_value_t = AlgorithmArg::Front)]
        algorithm: AlgorithmArg,
        /// k: steps to the full depth.
        #[arg(long, default_value_t = 5)]
        iterations: u32,
        /// Vertex normals: angle- or area-weighted.
        #[arg(long, value_enum, default_value_t = NormalsArg::Angle)]
        normals: NormalsArg,
        /// Skip the ray-cast initial step sizes (one fixed step epsilon / k).
        #[arg(long)]
        fixed_steps: bool,
        /// Output prefix.
        #[arg(long)]
        out: PathBuf,
        /// Print the statistics as JSON.
        #[arg(long)]
        json: bool,
    },
    /// Benchmarks (figures for BENCHMARKS.md).
    Bench {
        #[command(subcommand)]
        which: Bench,
    },
    /// Regenerate the bundled scene's procedural meshes.
    Assets {
        /// Output directory.
        #[arg(long, default_value_os_t = app::source_dir().join("scene/meshes"))]
        out: PathBuf,
    },
}

#[derive(Debug, Clone, Copy, clap::ValueEnum)]
enum AlgorithmArg {
    Front,
    Single,
}

#[derive(Debug, Clone, Copy, clap::ValueEnum)]
enum NormalsArg {
    Angle,
    Area,
}

#[derive(Debug, Subcommand)]
enum Bench {
    /// Loading and cleaning a mesh (default: the Stanford bunny from tests/data).
    Load {
        /// Mesh file.
        mesh: Option<PathBuf>,
        /// Measured runs.
        #[arg(long, default_value_t = 20)]
        runs: usize,
        /// Print JSON.
        #[arg(long)]
        json: bool,
    },
}

fn init_logging(g: &Global) {
    let level = if g.quiet { "error" } else { ["warn", "info", "debug", "trace"][g.verbose.min(3) as usize] };
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(format!("shatter={level},{level}")));
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_target(false)
        .try_init();
}

fn json<T: serde::Serialize>(v: &T) -> Result<String, Error> {
    serde_json::to_string_pretty(v).map_err(|e| Error::Internal(e.to_string()))
}

fn run(cli: Cli) -> Result<(), Error> {
    let g = GlobalOptions {
        config: cli.global.config.clone(),
        packages: cli.global.packages.clone(),
        skip_missing: cli.global.skip_missing,
    };
    let tty = std::io::stderr().is_terminal();
    match cli.command {
        Command::Demo { out } => {
            let cfg = g.config()?;
            let r = app::demo(&out, &cfg, tty)?;
            print!("{r}");
        }
        Command::Inspect { scene, json: as_json } => {
            let cfg = g.config()?;
            let r = app::inspect::inspect(&scene, &cfg)?;
            for w in &r.warnings {
                tracing::warn!("{w}");
            }
            if as_json {
                println!("{}", json(&r)?);
            } else {
                print!("{}", app::inspect::text(&r));
            }
        }
        Command::Bench { which: Bench::Load { mesh, runs, json: as_json } } => {
            let cfg = g.config()?;
            let path = mesh.unwrap_or_else(|| app::source_dir().join("tests/data/stanford-bunny.obj"));
            let b = app::bench::load(&path, runs, &cfg, tty)?;
            if as_json {
                println!("{}", json(&b)?);
            } else {
                println!(
                    "{}: {} triangles, {} runs\n  parse {:.2} ms, clean {:.2} ms, load+clean {:.2} ms (min {:.2} ms), analysis {:.2} ms",
                    b.file,
                    b.input_triangles,
                    b.runs,
                    b.parse_median_s * 1e3,
                    b.clean_median_s * 1e3,
                    b.load_clean_median_s * 1e3,
                    b.load_clean_min_s * 1e3,
                    b.analyze_median_s * 1e3
                );
            }
        }
        Command::Shell {
            mesh,
            thickness,
            relative,
            algorithm,
            iterations,
            normals,
            fixed_steps,
            out,
            json: as_json,
        } => {
            let cfg = g.config()?;
            let params = shatter::shell::ShellParams {
                thickness,
                relative,
                algorithm: match algorithm {
                    AlgorithmArg::Front => shatter::shell::Algorithm::Front,
                    AlgorithmArg::Single => shatter::shell::Algorithm::Single,
                },
                iterations,
                normals: match normals {
                    NormalsArg::Angle => shatter::shell::NormalWeighting::Angle,
                    NormalsArg::Area => shatter::shell::NormalWeighting::Area,
                },
                initial_steps: !fixed_steps,
                ..Default::default()
            };
            let r = app::shell::run(&mesh, &params, &out, &cfg, tty)?;
            if as_json {
                println!("{}", json(&r)?);
            } else {
                let s = &r.stats;
                println!(
                    "{}: {} triangles, epsilon {:.4e} m, {}: {:.1} ms, {} rounds, {} collisions, {} rejected moves; depth mean {:.4e} min {:.4e} max {:.4e} m, {:.1}% at full depth, {} degenerate elements\nwrote {} and {}",
                    r.input,
                    r.triangles,
                    s.thickness,
                    s.algorithm,
                    s.timings.total_s * 1e3,
                    s.iterations,
                    s.collisions,
                    s.rejected_moves,
                    s.mean_depth,
                    s.min_depth,
                    s.max_depth,
                    s.full_depth_fraction * 100.0,
                    s.degenerate_elements,
                    r.files[0].display(),
                    r.files[1].display()
                );
            }
        }
        Command::Assets { out } => {
            for p in app::assets::write_all(&out)? {
                println!("wrote {}", p.display());
            }
        }
    }
    Ok(())
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    init_logging(&cli.global);
    match std::panic::catch_unwind(|| run(cli)) {
        Ok(Ok(())) => ExitCode::SUCCESS,
        Ok(Err(e)) => {
            let msg = e.to_string().replace('\n', " ");
            eprintln!("error: {msg}");
            ExitCode::from(e.exit_code() as u8)
        }
        Err(_) => {
            eprintln!("error: internal failure (a bug in shatter; please report it with the command line)");
            ExitCode::from(1)
        }
    }
}
