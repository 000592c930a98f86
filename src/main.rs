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
    /// Build every thick shell instead of taking it from the shell cache
    /// ($SHATTER_CACHE_DIR, else $XDG_CACHE_HOME/shatter or ~/.cache/shatter).
    #[arg(long, global = true)]
    no_cache: bool,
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
        /// Another experiment script on the bundled scene (default: scene/experiment.yaml).
        #[arg(long)]
        script: Option<PathBuf>,
    },
    /// Render a scene (URDF or mesh file) to a PNG: software rasteriser, shaded, shadows.
    Render {
        /// A URDF (.urdf, .xml) or a mesh (.stl, .obj, .dae).
        scene: PathBuf,
        /// The PNG to write.
        #[arg(long)]
        out: PathBuf,
        /// Image width, px.
        #[arg(long, default_value_t = 1280)]
        width: u32,
        /// Image height, px.
        #[arg(long, default_value_t = 720)]
        height: u32,
        /// Simulate the scene this many seconds first (no input: objects settle), s.
        #[arg(long, value_name = "T", allow_hyphen_values = true)]
        at: Option<f64>,
        /// Camera eye X,Y,Z, m (default: framed from --azimuth and --elevation).
        #[arg(long, value_parser = parse_vec3, allow_hyphen_values = true, value_name = "X,Y,Z")]
        eye: Option<[f64; 3]>,
        /// Point looked at X,Y,Z, m (default: the centre of the scene).
        #[arg(long, value_parser = parse_vec3, allow_hyphen_values = true, value_name = "X,Y,Z")]
        target: Option<[f64; 3]>,
        /// Camera azimuth, degrees from +x towards +y [default: -62].
        #[arg(long, allow_hyphen_values = true)]
        azimuth: Option<f64>,
        /// Camera elevation, degrees [default: 28].
        #[arg(long, allow_hyphen_values = true)]
        elevation: Option<f64>,
        /// Vertical field of view, degrees [default: 35].
        #[arg(long, allow_hyphen_values = true)]
        fov: Option<f64>,
        /// Title in the top left corner.
        #[arg(long)]
        title: Option<String>,
        /// Anti-aliasing: samples per pixel along each axis (1 to 4).
        #[arg(long, default_value_t = 3)]
        supersample: u32,
        /// Print the report as JSON.
        #[arg(long)]
        json: bool,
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
        /// Spatial structure of the collision broad phase.
        #[arg(long, value_enum, default_value_t = BroadArg::Bvh)]
        broad_phase: BroadArg,
        /// epsilon_min as a fraction of epsilon: a vertex stops when its step falls below it.
        #[arg(long, default_value_t = shatter::shell::ShellParams::default().min_step)]
        min_step: f64,
        /// Output prefix.
        #[arg(long)]
        out: PathBuf,
        /// Print the statistics as JSON.
        #[arg(long)]
        json: bool,
    },
    /// Break one object with an impulse; write DIR/fracture.json, DIR/fragment_NNN.obj and DIR/intact.obj.
    Fracture {
        /// A URDF (its first breakable link, or --link) or a mesh file (.stl, .obj, .dae).
        scene: PathBuf,
        /// The URDF link to break.
        #[arg(long)]
        link: Option<String>,
        /// Material name (default: the link's, or the config's default_material).
        #[arg(long)]
        material: Option<String>,
        /// Shell thickness, m (default: the link's, or the material's default).
        #[arg(long)]
        thickness: Option<f64>,
        /// Impulse X,Y,Z, N*s.
        #[arg(long, value_parser = parse_vec3, allow_hyphen_values = true, value_name = "X,Y,Z")]
        impulse: [f64; 3],
        /// Applied at the surface point nearest to X,Y,Z, m (world frame).
        #[arg(long, value_parser = parse_vec3, allow_hyphen_values = true, value_name = "X,Y,Z")]
        at: [f64; 3],
        /// Radius the impulse is spread over, m (0: one point).
        #[arg(long, default_value_t = 0.0)]
        radius: f64,
        /// Duration the impulse is spread over, s (0: one substep).
        #[arg(long, default_value_t = 0.0)]
        duration: f64,
        /// Fracture type.
        #[arg(long, value_enum, default_value_t = shatter::fracture::Mode::Coarse)]
        mode: shatter::fracture::Mode,
        /// Seed of the random choices.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Simulated time, s.
        #[arg(long, default_value_t = 0.01)]
        time: f64,
        /// Spring layers (default: one for brittle materials, two for ductile).
        #[arg(long, value_enum)]
        layers: Option<LayersArg>,
        /// Split edges longer than this before fracture, m (default: automatic).
        #[arg(long)]
        max_edge: Option<f64>,
        /// At most this many cracks initiated per substep (0: no limit).
        #[arg(long)]
        max_splits: Option<usize>,
        /// Limit the spring stage to an active region with this margin
        /// (median edge lengths); default: the whole object.
        #[arg(long)]
        active_region: Option<f64>,
        /// Output directory.
        #[arg(long)]
        out: PathBuf,
        /// Print the report as JSON instead of one line.
        #[arg(long)]
        json: bool,
    },
    /// Turn an experiment script (YAML: timed impacts and projectiles) into an
    /// MCAP bag of input messages (/impacts, /projectiles), stamped with simulated time.
    Impacts {
        /// The experiment script (see scene/experiment.yaml).
        script: PathBuf,
        /// The bag to write (.mcap; a directory with --rosbag2-dir).
        #[arg(long)]
        out: PathBuf,
        /// Write a rosbag2 directory: OUT/OUT_0.mcap and OUT/metadata.yaml.
        #[arg(long)]
        rosbag2_dir: bool,
    },
    /// Re-run a bag's inputs (impacts, projectiles, contact reports, /robot_description) in
    /// simulated time, as fast as possible, and write what the node would
    /// have published (and the inputs) to a new bag. Deterministic.
    Replay {
        /// The bag: an .mcap file or a rosbag2 directory (metadata.yaml + .mcap).
        input: PathBuf,
        /// Scene (URDF or mesh). Default: the bag's /robot_description, else the bundled scene.
        #[arg(long)]
        scene: Option<PathBuf>,
        /// The bag to write (.mcap; a directory with --rosbag2-dir). Optional with --publish.
        #[arg(long)]
        out: Option<PathBuf>,
        /// Write a rosbag2 directory: OUT/OUT_0.mcap and OUT/metadata.yaml.
        #[arg(long)]
        rosbag2_dir: bool,
        /// Then play the output onto DDS at real time, like `ros2 bag play` (inputs not
        /// played). Domain: ROS_DOMAIN_ID.
        #[arg(long)]
        publish: bool,
        /// Play at X times real time (implies --publish).
        #[arg(long, value_name = "X")]
        rate: Option<f64>,
        /// Publish on the loopback interface only (with --publish).
        #[arg(long)]
        localhost: bool,
        /// Wait before the first message is published, s (discovery).
        #[arg(long, default_value_t = 1.0)]
        delay: f64,
        /// Use everything readable of a damaged bag and count the damage.
        #[arg(long)]
        lenient: bool,
        /// Rename a topic as it is read, FROM:=TO (repeatable).
        #[arg(long, value_name = "FROM:=TO")]
        remap: Vec<String>,
        /// Simulated time after the last input or message, s.
        #[arg(long, default_value_t = 1.0)]
        settle: f64,
        /// Print the report as JSON.
        #[arg(long)]
        json: bool,
    },
    /// Run the ROS 2 node: subscribes /impacts and /projectiles, publishes
    /// /fragments, /fracture_events, /tf, /tf_static and /markers; stops on
    /// Ctrl-C or SIGTERM.
    Node {
        /// Scene (URDF or mesh file). Default: the bundled scene.
        #[arg(long)]
        scene: Option<PathBuf>,
        /// Use only the loopback interface (127.0.0.1) for DDS.
        #[arg(long)]
        localhost: bool,
        /// Node name.
        #[arg(long, default_value = "shatter")]
        name: String,
        /// Simulated time of the spring and fracture stages per hit, s
        /// (default: the config's session.world.window, 0.002).
        #[arg(long)]
        window: Option<f64>,
        /// Period of the fixed-step simulation loop, s (default: the
        /// config's session.step, 1/60).
        #[arg(long)]
        step: Option<f64>,
        /// Impacts with a larger impulse are rejected, N*s (default: the
        /// config's session.limits.max_impulse, 100).
        #[arg(long)]
        max_impulse: Option<f64>,
        /// Free-running simulated time: steps back to back, /clock published.
        #[arg(long)]
        fast: bool,
        /// Stop after this many seconds (default: run until a signal).
        #[arg(long)]
        run_for: Option<f64>,
        /// Record what the node publishes and the inputs it acts on to this
        /// MCAP file (flushed every second; readable after a kill).
        #[arg(long)]
        record: Option<PathBuf>,
        /// ROS arguments, as rclcpp takes them: --ros-args -r __node:=NAME
        /// -r __ns:=/NS -r FROM:=TO -p NAME:=VALUE --params-file FILE.
        #[arg(trailing_var_arg = true, allow_hyphen_values = true, value_name = "--ros-args ...")]
        ros_args: Vec<String>,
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
    Ccd,
}

#[derive(Debug, Clone, Copy, clap::ValueEnum)]
enum LayersArg {
    One,
    Two,
}

impl From<LayersArg> for shatter::springs::Layers {
    fn from(l: LayersArg) -> Self {
        match l {
            LayersArg::One => shatter::springs::Layers::One,
            LayersArg::Two => shatter::springs::Layers::Two,
        }
    }
}

#[derive(Debug, Clone, Copy, clap::ValueEnum)]
enum BroadArg {
    Grid,
    Bvh,
}

#[derive(Debug, Clone, Copy, clap::ValueEnum)]
enum NormalsArg {
    Angle,
    Area,
}

#[derive(Debug, Subcommand)]
enum Bench {
    /// Run time against error of the spring integrators; writes a CSV and a Pareto plot.
    Accuracy {
        /// Simulated time per run, s.
        #[arg(long, default_value_t = 1.0 / 30.0)]
        duration: f64,
        /// Output directory.
        #[arg(long, default_value_os_t = app::source_dir().join("bench"))]
        out: PathBuf,
    },
    /// What idle objects cost: scenes of N intact cows, a quiet second and
    /// a second that starts with one impact (wall time per simulated second).
    Idle {
        /// Cow counts.
        #[arg(long, value_delimiter = ',', default_values_t = [1, 10, 100])]
        cows: Vec<usize>,
        /// Runs per count (median).
        #[arg(long, default_value_t = 3)]
        runs: usize,
    },
    /// MCAP bag write and read throughput on a synthetic node recording.
    Bag {
        /// Simulated seconds to record (100 Hz /tf and /fragments).
        #[arg(long, default_value_t = 60.0)]
        seconds: f64,
    },
    /// Spring-integrator throughput on the cow (one and two layers).
    Springs {
        /// Symplectic steps per run.
        #[arg(long, default_value_t = 2000)]
        steps: usize,
        /// Implicit steps per run (0: skip the implicit rows).
        #[arg(long, default_value_t = 20)]
        implicit_steps: usize,
        /// Runs per row (the median is reported).
        #[arg(long, default_value_t = 5)]
        runs: usize,
        /// Threads (the goals are for one core).
        #[arg(long, default_value_t = 1)]
        threads: usize,
    },
    /// Thick-shell construction on cow, spot, a 12k-triangle model and the bunny
    /// (the paper's Table 1 form).
    Shell {
        /// Thickness as fractions of the bounding-box diagonal.
        #[arg(long, value_delimiter = ',', default_values_t = [0.01, 0.02, 0.05])]
        eps: Vec<f64>,
        /// Algorithms.
        #[arg(long, value_enum, value_delimiter = ',', default_values_t = [AlgorithmArg::Front, AlgorithmArg::Single, AlgorithmArg::Ccd])]
        algorithms: Vec<AlgorithmArg>,
        /// Only these models (cow, spot, spot-12k, bunny).
        #[arg(long, value_delimiter = ',')]
        models: Vec<String>,
        /// Also run front propagation with area-weighted normals and with fixed steps.
        #[arg(long)]
        variants: bool,
        /// Runs per cell (median).
        #[arg(long, default_value_t = 3)]
        runs: usize,
        /// Threads for the shell builder (1: `ShellParams.parallel` off, no
        /// thread pool; 0: all cores).
        #[arg(long, default_value_t = 0)]
        threads: usize,
        /// Print JSON instead of the Markdown table.
        #[arg(long)]
        json: bool,
    },
    /// The paper's Table 2: frames/s of fine, coarse and large-fragment fracture
    /// on a wall, the cow and an 11k-vertex cow (one spring layer, 1/60 s frames).
    Fracture {
        /// Frames per cell.
        #[arg(long, default_value_t = 2)]
        frames: usize,
        /// Limit the spring stage to an active region with this margin
        /// (median edge lengths); default: the whole object.
        #[arg(long)]
        active_region: Option<f64>,
        /// Print JSON instead of the Markdown table.
        #[arg(long)]
        json: bool,
    },
    /// Rigid fragments falling onto a table (dt 1/240 s): steps/s, and the time
    /// to turn the fragments into bodies; rigid parameters from `--config`'s
    /// `session.world.rigid`.
    Rigid {
        /// Fragment counts.
        #[arg(long, value_delimiter = ',', default_values_t = [10usize, 100, 1000])]
        fragments: Vec<usize>,
        /// Steps per run.
        #[arg(long, default_value_t = 480)]
        steps: usize,
        /// Also run each count piled 10 layers high.
        #[arg(long)]
        pile: bool,
        /// Print JSON instead of the Markdown table.
        #[arg(long)]
        json: bool,
    },
    /// The conversion of fragments written by `shatter fracture` (DIR's
    /// fragment_*.obj, density from its fracture.json) into rigid bodies:
    /// time per batch and per collider kind; and the time to break the
    /// intact object (intact.obj) into them, as the world does.
    Convert {
        /// Output directory of `shatter fracture`.
        dir: PathBuf,
        /// Runs (the median is reported).
        #[arg(long, default_value_t = 5)]
        runs: usize,
        /// Print JSON instead of the Markdown table.
        #[arg(long)]
        json: bool,
    },
    /// Active regions against the full simulation: crack impulse, displacement
    /// error and work on the tile, the cow and the vase.
    Region {
        /// Margins to try, median edge lengths.
        #[arg(long, value_delimiter = ',', default_values_t = [1.0f64, 3.0, 6.0])]
        margins: Vec<f64>,
        /// Growth threshold: border-spring strain as a fraction of the failure strain.
        #[arg(long, default_value_t = 1e-3)]
        grow: f64,
        /// Contact time the impulse is spread over, s.
        #[arg(long, default_value_t = 1e-4)]
        contact: f64,
        /// Simulated time per trial, s.
        #[arg(long, default_value_t = 0.002)]
        time: f64,
        /// Print JSON instead of the Markdown table.
        #[arg(long)]
        json: bool,
    },
    /// Mesh resolution against cost and crack impulse: the bundled scene's
    /// breakable objects at several edge counts across their diagonal.
    Resolution {
        /// Edges across each object's bounding-box diagonal (the default
        /// resolution is 40).
        #[arg(long, value_delimiter = ',', default_values_t = [16.0f64, 25.0, 32.0, 40.0, 50.0])]
        edges: Vec<f64>,
        /// Objects of the bundled scene.
        #[arg(long, value_delimiter = ',', default_values_t = ["vase".to_string(), "glass".into(), "tile".into(), "box".into()])]
        objects: Vec<String>,
        /// Longest simulated time per trial (a trial stops at its first split), s.
        #[arg(long, default_value_t = 0.001)]
        time: f64,
        /// Print JSON instead of the Markdown table.
        #[arg(long)]
        json: bool,
    },
    /// shatter against rapier3d's own soft bodies with tearing: the cow and the
    /// 600-vertex wall, one soft material, one impact, each against its own
    /// converged reference.
    Soft {
        /// Simulated time, s.
        #[arg(long, default_value_t = 0.1)]
        time: f64,
        /// Speed given to the hit points, m/s.
        #[arg(long, default_value_t = 8.0)]
        speed: f64,
        /// rapier's time step, s.
        #[arg(long, default_value_t = 1.0 / 60.0)]
        dt: f64,
        /// rapier's substeps per step (its reference: 4x).
        #[arg(long, default_value_t = 4)]
        substeps: usize,
        /// Print JSON instead of the Markdown table.
        #[arg(long)]
        json: bool,
    },
    /// Breaking-impulse convergence: the 20 x 20 cm x 8 mm ceramic tile hit at
    /// its centre, over mesh resolution and time step.
    Convergence {
        /// Spring layers.
        #[arg(long, value_enum, default_value_t = LayersArg::Two)]
        layers: LayersArg,
        /// Cells per side of the tile meshes.
        #[arg(long, value_delimiter = ',', default_values_t = [8u32, 16, 32, 64])]
        cells: Vec<u32>,
        /// Radius the impulse is spread over, m.
        #[arg(long, default_value_t = 0.01)]
        radius: f64,
        /// What counts as breaking: the first crack, or two pieces of 1% of the mass.
        #[arg(long, value_enum, default_value_t = app::fracture_bench::Criterion::Crack)]
        criterion: app::fracture_bench::Criterion,
        /// Contact time the impulse is spread over, s.
        #[arg(long, default_value_t = 1e-4)]
        contact: f64,
        /// Simulated time per trial, s.
        #[arg(long, default_value_t = 0.002)]
        time: f64,
        /// Print JSON instead of the Markdown table.
        #[arg(long)]
        json: bool,
    },
    /// The software renderer: the bundled scene and a 100k-triangle scene at
    /// 1280 x 720, supersampling 1 to 3, all threads and one.
    Render {
        /// Renders per row (median).
        #[arg(long, default_value_t = 5)]
        runs: usize,
        /// Image width, px.
        #[arg(long, default_value_t = 1280)]
        width: u32,
        /// Image height, px.
        #[arg(long, default_value_t = 720)]
        height: u32,
        /// Print JSON instead of the Markdown table.
        #[arg(long)]
        json: bool,
    },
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

/// Parses "X,Y,Z" into three finite numbers.
fn parse_vec3(s: &str) -> Result<[f64; 3], String> {
    let v: Vec<f64> = s
        .split(',')
        .map(|c| c.trim().parse::<f64>().map_err(|e| format!("'{c}': {e}")))
        .collect::<Result<_, _>>()?;
    match v[..] {
        [x, y, z] if v.iter().all(|c| c.is_finite()) => Ok([x, y, z]),
        [_, _, _] => Err("components must be finite".into()),
        _ => Err(format!("expected X,Y,Z (three numbers), got {} in '{s}'", v.len())),
    }
}

/// Writes to stdout; a closed pipe (`shatter ... | head`) ends the program
/// quietly instead of panicking.
fn emit_str(s: &str) {
    use std::io::Write;
    let mut out = std::io::stdout().lock();
    if let Err(e) = out.write_all(s.as_bytes()).and_then(|_| out.flush()) {
        if e.kind() == std::io::ErrorKind::BrokenPipe {
            std::process::exit(0);
        }
        eprintln!("error: cannot write to stdout: {e}");
        std::process::exit(1);
    }
}

macro_rules! emit {
    ($($t:tt)*) => { emit_str(&format!($($t)*)) };
}

macro_rules! emitln {
    ($($t:tt)*) => { emit_str(&(format!($($t)*) + "\n")) };
}

fn init_logging(g: &Global) {
    let level = if g.quiet { "error" } else { ["warn", "info", "debug", "trace"][g.verbose.min(3) as usize] };
    let filter = tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| {
        // RustDDS warns about every datagram above 1500 bytes and every
        // peer without locators: only its errors unless -vv.
        let dds = if g.verbose >= 2 { level } else { "error" };
        tracing_subscriber::EnvFilter::new(format!("shatter={level},rustdds={dds},{level}"))
    });
    use tracing_subscriber::{layer::SubscriberExt, util::SubscriberInitExt, Layer};
    let stderr =
        tracing_subscriber::fmt::layer().with_writer(std::io::stderr).with_target(false).with_filter(filter);
    // The node's /rosout (idle unless `shatter node` runs).
    let _ = tracing_subscriber::registry().with(stderr).with(shatter::ros::rosout::layer()).try_init();
}

fn json<T: serde::Serialize>(v: &T) -> Result<String, Error> {
    serde_json::to_string_pretty(v).map_err(|e| Error::Internal(e.to_string()))
}

fn run(cli: Cli) -> Result<(), Error> {
    let g = GlobalOptions {
        config: cli.global.config.clone(),
        packages: cli.global.packages.clone(),
        skip_missing: cli.global.skip_missing,
        no_cache: cli.global.no_cache,
    };
    let tty = std::io::stderr().is_terminal();
    match cli.command {
        Command::Demo { out, script } => {
            let cfg = g.config()?;
            let r = app::demo(&out, script.as_deref(), &cfg, tty)?;
            emit!("{r}");
        }
        Command::Render {
            scene,
            out,
            width,
            height,
            at,
            eye,
            target,
            azimuth,
            elevation,
            fov,
            title,
            supersample,
            json: as_json,
        } => {
            let cfg = g.config()?;
            let args = app::render::RenderArgs {
                scene,
                out,
                width,
                height,
                at,
                camera: app::render::CameraArgs { eye, target, azimuth, elevation, fov },
                title,
                supersample,
            };
            let r = app::render::run(&args, &cfg)?;
            if as_json {
                emitln!("{}", json(&r)?);
            } else {
                emitln!(
                    "wrote {} ({} x {} px, {} drawables, {} triangles, t = {:.3} s; render {:.0} ms)",
                    r.file.display(),
                    r.width,
                    r.height,
                    r.drawables,
                    r.triangles,
                    r.time,
                    r.render_s * 1e3
                );
            }
        }
        Command::Inspect { scene, json: as_json } => {
            let cfg = g.config()?;
            let r = app::inspect::inspect(&scene, &cfg)?;
            for w in &r.warnings {
                tracing::warn!("{w}");
            }
            if as_json {
                emitln!("{}", json(&r)?);
            } else {
                emit!("{}", app::inspect::text(&r));
            }
        }
        Command::Bench { which: Bench::Load { mesh, runs, json: as_json } } => {
            let cfg = g.config()?;
            let path = mesh.unwrap_or_else(|| app::source_dir().join("tests/data/stanford-bunny.obj"));
            let b = app::bench::load(&path, runs, &cfg, tty)?;
            if as_json {
                emitln!("{}", json(&b)?);
            } else {
                emitln!(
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
        Command::Fracture {
            scene,
            link,
            material,
            thickness,
            impulse,
            at,
            radius,
            duration,
            mode,
            seed,
            time,
            layers,
            max_edge,
            max_splits,
            active_region,
            out,
            json: as_json,
        } => {
            let cfg = g.config()?;
            let opts = app::fracture::FractureOptions {
                scene,
                link,
                material,
                thickness,
                impulse,
                at,
                radius,
                duration,
                mode,
                seed,
                time,
                layers: layers.map(Into::into),
                max_edge,
                max_splits,
                active_region,
                out,
            };
            let r = app::fracture::run(&opts, &cfg, std::io::stderr().is_terminal())?;
            if as_json {
                emitln!("{}", json(&r)?);
            } else {
                emitln!("{}", app::fracture::summary(&r));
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
            broad_phase,
            min_step,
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
                    AlgorithmArg::Ccd => shatter::shell::Algorithm::Ccd,
                },
                iterations,
                normals: match normals {
                    NormalsArg::Angle => shatter::shell::NormalWeighting::Angle,
                    NormalsArg::Area => shatter::shell::NormalWeighting::Area,
                },
                initial_steps: !fixed_steps,
                min_step,
                broad_phase: match broad_phase {
                    BroadArg::Grid => shatter::shell::BroadPhase::Grid,
                    BroadArg::Bvh => shatter::shell::BroadPhase::Bvh,
                },
                ..Default::default()
            };
            let r = app::shell::run(&mesh, &params, &out, &cfg, tty)?;
            if as_json {
                emitln!("{}", json(&r)?);
            } else {
                let s = &r.stats;
                emitln!(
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
        Command::Bench {
            which: Bench::Shell { eps, algorithms, models, variants, runs, threads, json: as_json },
        } => {
            let cfg = g.config()?;
            let mut all = app::bench::shell_models(&cfg)?;
            if !models.is_empty() {
                all.retain(|(n, _)| models.iter().any(|m| m == n));
            }
            let algs: Vec<_> = algorithms
                .iter()
                .map(|a| match a {
                    AlgorithmArg::Front => shatter::shell::Algorithm::Front,
                    AlgorithmArg::Single => shatter::shell::Algorithm::Single,
                    AlgorithmArg::Ccd => shatter::shell::Algorithm::Ccd,
                })
                .collect();
            let cells = app::bench::shell(&all, &eps, &algs, variants, runs, threads, tty)?;
            if as_json {
                emitln!("{}", json(&cells)?);
            } else {
                emit!("{}", app::bench::shell_table(&cells));
            }
        }
        Command::Bench { which: Bench::Convert { dir, runs, json: as_json } } => {
            let rigid = g.config()?.session.world.rigid;
            let set = app::bench::fracture_fragments(&dir)?;
            let row = shatter::rigid::bench::convert(&set.fragments, set.density, runs, &rigid)?;
            let broken = match &set.intact {
                Some(intact) => Some(shatter::rigid::bench::break_object(
                    intact,
                    &set.fragments,
                    set.density,
                    runs,
                    &rigid,
                )?),
                None => None,
            };
            if as_json {
                emitln!("{}", json(&serde_json::json!({"convert": row, "break": broken}))?);
            } else {
                emitln!(
                    "{} fragments, {} bodies: {:.2} ms (median of {runs})",
                    row.fragments,
                    row.bodies,
                    row.convert_ms
                );
                emitln!("| collider | bodies | ms, one at a time | most vertices |");
                emitln!("|---|---|---|---|");
                for k in &row.by_kind {
                    emitln!("| {} | {} | {:.2} | {} |", k.kind, k.bodies, k.ms, k.max_vertices);
                }
                match broken {
                    Some(b) => {
                        emitln!(
                            "breaking the intact object ({}, added in {:.2} ms) into them: {:.2} ms, {} bodies; \
                             the largest ({:.1}% of the mass) {} its decomposition",
                            b.object_collider,
                            b.object_ms,
                            b.break_ms,
                            b.bodies,
                            100.0 * b.largest_share,
                            if b.inherited { "kept" } else { "did not keep" }
                        );
                        emitln!(
                            "- its collider: {} parts, covering its vertices to {:.4} m, standing off it by up \
                             to {:.4} m; one made for it ({}): {} parts, to {:.4} m, standing off by up to {:.4} m",
                            b.largest.parts,
                            b.largest.outside_m,
                            b.largest.standoff_m,
                            b.largest_fresh_collider,
                            b.largest_fresh.parts,
                            b.largest_fresh.outside_m,
                            b.largest_fresh.standoff_m
                        );
                        emitln!(
                            "- its collider reaches up to {:.4} m (mean {:.4} m) beyond the one made for it, \
                             which reaches up to {:.4} m (mean {:.4} m) beyond it",
                            b.beyond_fresh_m[0],
                            b.beyond_fresh_m[1],
                            b.fresh_beyond_m[0],
                            b.fresh_beyond_m[1]
                        );
                    }
                    None => emitln!("(no intact.obj with fragment poses in the report: breaking not timed)"),
                }
            }
        }
        Command::Bench { which: Bench::Rigid { fragments, steps, pile, json: as_json } } => {
            use shatter::rigid::bench::{bench_layout, Layout};
            let rigid = g.config()?.session.world.rigid;
            let mut rows = vec![];
            for &n in &fragments {
                rows.push(("spread", bench_layout(n, steps, Layout::Spread, &rigid)?));
                if pile {
                    rows.push(("pile", bench_layout(n, steps, Layout::Pile, &rigid)?));
                }
            }
            if as_json {
                let v: Vec<_> =
                    rows.iter().map(|(l, r)| serde_json::json!({"layout": l, "row": r})).collect();
                emitln!("{}", json(&v)?);
            } else {
                emitln!("| fragments | layout | dt s | convert ms | steps/s | busy steps | busy steps/s | sleeping at end |");
                emitln!("|---|---|---|---|---|---|---|---|");
                for (l, r) in rows {
                    emitln!(
                        "| {} | {} | {:.5} | {:.2} | {:.0} | {} | {:.0} | {} |",
                        r.n,
                        l,
                        r.dt,
                        r.convert_ms,
                        r.steps_per_s,
                        r.busy_steps,
                        r.busy_steps_per_s,
                        r.sleeping
                    );
                }
            }
        }
        Command::Bench { which: Bench::Fracture { frames, active_region, json: as_json } } => {
            let cfg = g.config()?;
            let region = active_region
                .map(|m| shatter::pipeline::ActiveRegion { margin_edges: m, ..Default::default() });
            let rows = app::fracture_bench::table2(&cfg, frames, region, tty)?;
            if as_json {
                emitln!("{}", json(&rows)?);
            } else {
                emit!("{}", app::fracture_bench::table2_table(&rows));
            }
        }
        Command::Bench { which: Bench::Resolution { edges, objects, time, json: as_json } } => {
            let cfg = g.config()?;
            let rows = app::fracture_bench::resolution_study(&cfg, &objects, &edges, time, tty)?;
            if as_json {
                emitln!("{}", json(&rows)?);
            } else {
                emit!("{}", app::fracture_bench::resolution_table(&rows));
            }
        }
        Command::Bench { which: Bench::Soft { time, speed, dt, substeps, json: as_json } } => {
            let cfg = g.config()?;
            if !(time.is_finite()
                && time > 0.0
                && dt.is_finite()
                && dt > 0.0
                && substeps > 0
                && speed.is_finite())
            {
                return Err(Error::Usage("bench soft: --time, --dt and --substeps must be positive".into()));
            }
            let opts = app::soft_bench::SoftBenchOptions { time, speed, dt, substeps };
            let rows = app::soft_bench::run(&cfg, &opts, tty)?;
            if as_json {
                emitln!("{}", json(&rows)?);
            } else {
                emit!("{}", app::soft_bench::table(&rows));
            }
        }
        Command::Bench { which: Bench::Region { margins, grow, contact, time, json: as_json } } => {
            let cfg = g.config()?;
            let rows = app::fracture_bench::region_study(&cfg, &margins, grow, contact, time, tty)?;
            if as_json {
                emitln!("{}", json(&rows)?);
            } else {
                emit!("{}", app::fracture_bench::region_table(&rows));
            }
        }
        Command::Bench {
            which: Bench::Convergence { layers, cells, radius, criterion, contact, time, json: as_json },
        } => {
            let cfg = g.config()?;
            let layers = match layers {
                LayersArg::One => shatter::springs::Layers::One,
                LayersArg::Two => shatter::springs::Layers::Two,
            };
            let rows = app::fracture_bench::convergence(
                &cfg,
                layers,
                &cells,
                (radius, contact, criterion),
                time,
                tty,
            )?;
            if as_json {
                emitln!("{}", json(&rows)?);
            } else {
                emit!("{}", app::fracture_bench::convergence_table(&rows));
            }
        }
        Command::Bench { which: Bench::Idle { cows, runs } } => {
            let cfg = g.config()?;
            let r = app::bench::idle(&cfg, &cows, runs, tty)?;
            emitln!("{}", json(&r)?);
        }
        Command::Bench { which: Bench::Bag { seconds } } => {
            let r = app::bench::bag(seconds)?;
            emitln!("{}", json(&r)?);
        }
        Command::Bench { which: Bench::Render { runs, width, height, json: as_json } } => {
            let cfg = g.config()?;
            let rows = app::render::bench(&cfg, width, height, runs)?;
            if as_json {
                emitln!("{}", json(&rows)?);
            } else {
                emit!("{}", app::render::bench_table(&rows));
            }
        }
        Command::Bench { which: Bench::Springs { steps, implicit_steps, runs, threads } } => {
            let cfg = g.config()?;
            let opts = app::bench::SpringsBenchOptions { steps, implicit_steps, runs, threads };
            let rows = app::bench::springs(&cfg, &opts)?;
            emitln!("| model | layers | points | springs | integrator | dt s | steps/s | best run, steps/s | ns/spring/step | CG iterations |");
            emitln!("|---|---|---|---|---|---|---|---|---|---|");
            for r in rows {
                emitln!(
                    "| {} | {} | {} | {} | {} | {:.3e} | {:.0} | {:.0} | {:.2} | {:.1} |",
                    r.model,
                    r.layers,
                    r.points,
                    r.springs,
                    r.integrator,
                    r.dt,
                    r.steps_per_s,
                    r.best_steps_per_s,
                    r.ns_per_spring,
                    r.cg_iterations
                );
            }
        }
        Command::Bench { which: Bench::Accuracy { duration, out } } => {
            let cfg = g.config()?;
            let models = app::accuracy::models(&cfg)?;
            let rows = app::accuracy::run(&models, duration, tty)?;
            let csv = out.join("accuracy.csv");
            let png = out.join("accuracy.png");
            app::output::write_atomic(&csv, app::accuracy::csv(&rows).as_bytes())?;
            app::accuracy::plot(&rows, &png)?;
            emit!("{}", app::accuracy::csv(&rows));
            emitln!("wrote {} and {}", csv.display(), png.display());
        }
        Command::Impacts { script, out, rosbag2_dir } => {
            let r = app::impacts::impacts(&app::impacts::ImpactsOptions { script, out, rosbag2_dir })?;
            emitln!(
                "wrote {}: {} impacts, {} projectiles over {} s",
                r.file.display(),
                r.impacts,
                r.projectiles,
                r.duration
            );
        }
        Command::Replay {
            input,
            scene,
            out,
            rosbag2_dir,
            publish,
            rate,
            localhost,
            delay,
            lenient,
            remap,
            settle,
            json: as_json,
        } => {
            let cfg = g.config()?;
            let remap = remap.iter().map(|r| app::replay::parse_remap(r)).collect::<Result<Vec<_>, _>>()?;
            if !(delay.is_finite() && delay >= 0.0) {
                return Err(Error::Usage(format!("--delay {delay} s: must be a non-negative number")));
            }
            let publish = (publish || rate.is_some()).then(|| shatter::ros::play::PlayOptions {
                rate: rate.unwrap_or(1.0),
                localhost,
                delay,
                ..Default::default()
            });
            let opts = app::replay::ReplayOptions {
                input,
                scene,
                out,
                rosbag2_dir,
                lenient,
                remap,
                settle,
                publish,
            };
            let r = app::replay::replay(&opts, &cfg, tty)?;
            if as_json {
                emitln!("{}", json(&r)?);
            } else {
                emit!("{}", app::replay::text(&r));
            }
        }
        Command::Node {
            scene,
            localhost,
            name,
            window,
            step,
            max_impulse,
            fast,
            run_for,
            record,
            ros_args,
        } => {
            let cfg = g.config()?;
            let mut session = cfg.session.clone();
            for (what, v, slot) in [
                ("--window", window, &mut session.world.window),
                ("--step", step, &mut session.step),
                ("--max-impulse", max_impulse, &mut session.limits.max_impulse),
            ] {
                if let Some(v) = v {
                    if !(v.is_finite() && v > 0.0) {
                        return Err(Error::Springs(shatter::springs::SpringError::Input(format!(
                            "{what} must be positive, got {v}"
                        ))));
                    }
                    *slot = v;
                }
            }
            let opts = shatter::ros::NodeOptionsArgs {
                scene,
                localhost,
                name,
                session,
                fast,
                run_for,
                record,
                ros_args,
                ..Default::default()
            };
            let r = shatter::ros::run(&opts, &cfg)?;
            emitln!("{}", serde_json::to_string(&r).map_err(|e| Error::Internal(e.to_string()))?);
        }
        Command::Assets { out } => {
            for p in app::assets::write_all(&out)? {
                emitln!("wrote {}", p.display());
            }
        }
    }
    Ok(())
}

fn main() -> ExitCode {
    // A bug must still end in one line (and exit code 1), not a backtrace.
    std::panic::set_hook(Box::new(|info| {
        let msg = info
            .payload()
            .downcast_ref::<&str>()
            .map(|s| s.to_string())
            .or_else(|| info.payload().downcast_ref::<String>().cloned())
            .unwrap_or_default();
        let at = info.location().map(|l| format!(" at {}:{}", l.file(), l.line())).unwrap_or_default();
        eprintln!(
            "error: internal failure: {msg}{at} (a bug in shatter; please report it with the command line)"
        );
    }));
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
