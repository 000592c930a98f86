//! The on-disk shell cache (issue 10): a scene's second run does no shell
//! work.
//!
//! Entry point: [`open`], the [`ShellStore`] the `cache:` section of the
//! config asks for: a [`DiskStore`] in [`dir`] (`$SHATTER_CACHE_DIR`, else
//! `cache.dir`, else `$XDG_CACHE_HOME/shatter`, else
//! `$HOME/.cache/shatter`), or [`NoStore`] when it is off (`cache.enabled:
//! false`, `--no-cache`). The pipeline sees only the trait
//! ([`crate::pipeline::thick_shell`]); this is the only module that reads
//! or writes shell files.
//!
//! - One file per shell, `shells/<key>.shell`. The key is BLAKE3 of the
//!   input mesh (positions as exact f64 bits, triangles, colours as f32
//!   bits), the resolution preprocessing and every shell parameter: the
//!   [`ShellQuery`]. The file's header holds the format version
//!   ([`FORMAT_VERSION`]) and a fingerprint of the code that builds shells
//!   ([`fingerprint`]: the crate version and the compiled-in sources of
//!   `shell`, `mesh`, `geom` and `pipeline`). A file of another version or
//!   other code is a miss, and its rebuilt shell overwrites it in place.
//! - The payload is the preprocessed mesh and the shell, every f64 and f32
//!   as its bits, little-endian: a cached shell is the built one, bit for
//!   bit. The file ends with BLAKE3 of everything before it. A bad
//!   checksum, a truncated or unreadable file, or a payload that does not
//!   decode to a consistent shell is a miss (a warning), and is rebuilt.
//! - Writes go to a temporary file in the same directory, then a rename:
//!   a concurrent run or a crash never leaves half a file under a key. A
//!   file lost to a crash before it reached the disk fails its checksum.
//! - A failure of the cache is never an error of the run: a write that
//!   fails (read-only directory, disk full) is a warning and the shell just
//!   built is used; a read that fails is a miss.
//!
//! Files are a few hundred kB per object (about 100 bytes per vertex).
//! Nothing is evicted: delete the directory to clear it.

use std::{
    io::Write,
    path::{Path, PathBuf},
    sync::{
        atomic::{AtomicBool, AtomicU64, Ordering},
        Arc, OnceLock,
    },
};

use serde::{Deserialize, Serialize};

use crate::{
    geom::{P3, V3},
    mesh::TriMesh,
    pipeline::{NoStore, Resolution, ShellQuery, ShellStore},
    shell::{Algorithm, BroadPhase, NormalWeighting, Shell, ShellParams, ShellStats, ShellTimings},
};

/// Version of the file layout; a file of another version is rebuilt.
pub const FORMAT_VERSION: u32 = 1;

/// The first bytes of every cache file.
const MAGIC: &[u8; 8] = b"SHATSHL\0";

/// BLAKE3 output, bytes.
const HASH: usize = 32;

/// Magic, version, fingerprint, key, payload length.
const HEADER: usize = 8 + 4 + HASH + HASH + 8;

/// The environment variable that names the cache directory (over the
/// config and the XDG default).
pub const DIR_ENV: &str = "SHATTER_CACHE_DIR";

/// The `cache:` section of the config (config struct).
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct CacheConfig {
    /// Keep thick shells on disk between runs (false: build every time,
    /// as `--no-cache`).
    pub enabled: bool,
    /// The cache directory (relative: to the config file); None: from the
    /// environment (see [`dir`]). `$SHATTER_CACHE_DIR` overrides it.
    pub dir: Option<PathBuf>,
}

impl Default for CacheConfig {
    fn default() -> Self {
        CacheConfig { enabled: true, dir: None }
    }
}

/// Why a cache file was not used or not written. Never fatal: the store
/// reports it as a warning and builds the shell.
#[derive(Debug, thiserror::Error)]
pub enum CacheError {
    /// Reading or writing the file (or its directory) failed.
    #[error("shell cache {}: {what}: {source}", path.display())]
    Io {
        /// The file or directory.
        path: PathBuf,
        /// What was being done.
        what: &'static str,
        /// Why it failed.
        source: std::io::Error,
    },
    /// The file is damaged (checksum, length, layout, contents).
    #[error("shell cache {}: corrupt: {what}", path.display())]
    Corrupt {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        what: String,
    },
    /// The file is of another format version or was written by other shell
    /// code (an older or newer shatter).
    #[error("shell cache {}: {what}", path.display())]
    Stale {
        /// The file.
        path: PathBuf,
        /// Which mismatch.
        what: String,
    },
}

/// What a [`DiskStore`] did since it was made (counts).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct CacheStats {
    /// Shells read from a file.
    pub hits: u64,
    /// Lookups that found no file.
    pub misses: u64,
    /// Lookups that found a file they could not use (corrupt, stale,
    /// unreadable); the shell was rebuilt.
    pub invalid: u64,
    /// Shells written.
    pub writes: u64,
    /// Shells that could not be written (the run went on without).
    pub write_errors: u64,
}

/// The cache directory `config` selects (relative paths against
/// `base_dir`), from the process environment; None when neither the config
/// nor `SHATTER_CACHE_DIR`, `XDG_CACHE_HOME` or `HOME` names one.
pub fn dir(config: &CacheConfig, base_dir: &Path) -> Option<PathBuf> {
    dir_from(config, base_dir, &|k| std::env::var_os(k))
}

/// [`dir`] with the environment given as a lookup.
fn dir_from(
    config: &CacheConfig,
    base_dir: &Path,
    env: &dyn Fn(&str) -> Option<std::ffi::OsString>,
) -> Option<PathBuf> {
    let var = |k: &str| env(k).filter(|v| !v.is_empty()).map(PathBuf::from);
    if let Some(d) = var(DIR_ENV) {
        return Some(d);
    }
    if let Some(d) = &config.dir {
        return Some(if d.is_absolute() { d.clone() } else { base_dir.join(d) });
    }
    // The XDG base directory spec ignores relative values.
    if let Some(x) = var("XDG_CACHE_HOME").filter(|p| p.is_absolute()) {
        return Some(x.join("shatter"));
    }
    var("HOME").map(|h| h.join(".cache").join("shatter"))
}

/// The shell store of `config`: a [`DiskStore`] in [`dir`], or
/// [`NoStore`] when `cache.enabled` is false or no directory is known.
pub fn open(config: &crate::config::Config) -> Arc<dyn ShellStore> {
    if !config.cache.enabled {
        return Arc::new(NoStore);
    }
    match dir(&config.cache, &config.base_dir) {
        Some(d) => Arc::new(DiskStore::new(d)),
        None => {
            tracing::warn!(
                "shell cache off: no directory (set {DIR_ENV}, XDG_CACHE_HOME or HOME, or cache.dir)"
            );
            Arc::new(NoStore)
        }
    }
}

/// Shells kept as files in a directory (see the module doc).
#[derive(Debug)]
pub struct DiskStore {
    dir: PathBuf,
    hits: AtomicU64,
    misses: AtomicU64,
    invalid: AtomicU64,
    writes: AtomicU64,
    write_errors: AtomicU64,
    warned_write: AtomicBool,
}

impl DiskStore {
    /// A store in `dir` (created on the first write).
    pub fn new(dir: impl Into<PathBuf>) -> DiskStore {
        DiskStore {
            dir: dir.into(),
            hits: AtomicU64::new(0),
            misses: AtomicU64::new(0),
            invalid: AtomicU64::new(0),
            writes: AtomicU64::new(0),
            write_errors: AtomicU64::new(0),
            warned_write: AtomicBool::new(false),
        }
    }

    /// The cache directory.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// The file that holds the shell of `query`.
    pub fn path(&self, query: &ShellQuery<'_>) -> PathBuf {
        self.file(&key(query))
    }

    fn file(&self, key: &[u8; HASH]) -> PathBuf {
        self.dir.join("shells").join(format!("{}.shell", hex(key)))
    }

    /// What this store did so far.
    pub fn stats(&self) -> CacheStats {
        let g = |a: &AtomicU64| a.load(Ordering::Relaxed);
        CacheStats {
            hits: g(&self.hits),
            misses: g(&self.misses),
            invalid: g(&self.invalid),
            writes: g(&self.writes),
            write_errors: g(&self.write_errors),
        }
    }

    /// The stored shell of `query`: None if there is no file, an error if
    /// the file is unreadable, corrupt or stale.
    pub fn load(&self, query: &ShellQuery<'_>) -> Result<Option<Shell>, CacheError> {
        let k = key(query);
        let path = self.file(&k);
        let bytes = match std::fs::read(&path) {
            Ok(b) => b,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
            Err(source) => return Err(CacheError::Io { path, what: "cannot read", source }),
        };
        decode(&bytes, &k, &path).map(Some)
    }

    /// Writes `shell` as the shell of `query` (temporary file, then rename);
    /// returns the file.
    pub fn save(&self, query: &ShellQuery<'_>, shell: &Shell) -> Result<PathBuf, CacheError> {
        let k = key(query);
        let path = self.file(&k);
        let dir = path.parent().unwrap_or(&self.dir).to_path_buf();
        fn io<'a>(what: &'static str, path: &'a Path) -> impl FnOnce(std::io::Error) -> CacheError + 'a {
            move |source| CacheError::Io { path: path.to_path_buf(), what, source }
        }
        std::fs::create_dir_all(&dir).map_err(io("cannot create the directory", &dir))?;
        let bytes = encode(shell, &k);
        let mut tmp = tempfile::Builder::new()
            .prefix(".tmp-")
            .suffix(".shell")
            .tempfile_in(&dir)
            .map_err(io("cannot create a temporary file", &dir))?;
        tmp.write_all(&bytes).map_err(io("cannot write", tmp.path()))?;
        tmp.persist(&path).map_err(|e| CacheError::Io {
            path: path.clone(),
            what: "cannot rename",
            source: e.error,
        })?;
        Ok(path)
    }
}

impl ShellStore for DiskStore {
    fn get(&self, query: &ShellQuery<'_>) -> Option<Shell> {
        match self.load(query) {
            Ok(Some(s)) => {
                self.hits.fetch_add(1, Ordering::Relaxed);
                tracing::debug!("shell cache hit: {}", self.path(query).display());
                Some(s)
            }
            Ok(None) => {
                self.misses.fetch_add(1, Ordering::Relaxed);
                None
            }
            Err(e) => {
                self.invalid.fetch_add(1, Ordering::Relaxed);
                match e {
                    CacheError::Stale { .. } => tracing::info!("{e}; rebuilding the shell"),
                    _ => tracing::warn!("{e}; rebuilding the shell"),
                }
                None
            }
        }
    }

    fn put(&self, query: &ShellQuery<'_>, shell: &Shell) {
        match self.save(query, shell) {
            Ok(p) => {
                self.writes.fetch_add(1, Ordering::Relaxed);
                tracing::debug!("shell cached: {}", p.display());
            }
            Err(e) => {
                self.write_errors.fetch_add(1, Ordering::Relaxed);
                if self.warned_write.swap(true, Ordering::Relaxed) {
                    tracing::debug!("{e}; shell not cached");
                } else {
                    tracing::warn!(
                        "{e}; shell not cached, the run goes on (further cache write errors at debug level)"
                    );
                }
            }
        }
    }
}

/// The key of `query`: BLAKE3 of the input mesh (exact bits), the
/// resolution preprocessing and every shell parameter.
pub fn key(query: &ShellQuery<'_>) -> [u8; HASH] {
    let mut h = blake3::Hasher::new_derive_key("shatter shell cache key v1");
    let mut w = Vec::with_capacity(64 + query.mesh.positions.len() * 36);
    put_mesh(&mut w, query.mesh);
    match query.resolution {
        Resolution::Auto => w.push(0),
        Resolution::MaxEdge(l) => {
            w.push(1);
            put_f64(&mut w, l);
        }
        Resolution::Input => w.push(2),
        Resolution::Edges(n) => {
            w.push(3);
            put_f64(&mut w, n);
        }
    }
    // Every field, by destructuring: a new parameter does not compile until
    // it is part of the key.
    let ShellParams {
        thickness,
        relative,
        algorithm,
        iterations,
        min_step,
        max_rounds,
        normals,
        initial_steps,
        face_rays,
        broad_phase,
        parallel,
        max_depth,
    } = query.params;
    put_f64(&mut w, *thickness);
    w.push(*relative as u8);
    w.push(match algorithm {
        Algorithm::Front => 0,
        Algorithm::Single => 1,
        Algorithm::Ccd => 2,
    });
    w.extend_from_slice(&iterations.to_le_bytes());
    put_f64(&mut w, *min_step);
    w.extend_from_slice(&max_rounds.to_le_bytes());
    w.push(match normals {
        NormalWeighting::Angle => 0,
        NormalWeighting::Area => 1,
    });
    w.push(*initial_steps as u8);
    w.push(*face_rays as u8);
    w.push(match broad_phase {
        BroadPhase::Grid => 0,
        BroadPhase::Bvh => 1,
    });
    w.push(*parallel as u8);
    put_len(&mut w, max_depth.len());
    max_depth.iter().for_each(|&d| put_f64(&mut w, d));
    h.update(&w);
    *h.finalize().as_bytes()
}

/// The sources whose code decides a shell (the resolution preprocessing
/// and the shell stage with what they use), compiled in for [`fingerprint`].
const SOURCES: &[(&str, &str)] = &[
    ("geom/bvh.rs", include_str!("geom/bvh.rs")),
    ("geom/ccd.rs", include_str!("geom/ccd.rs")),
    ("geom/grid.rs", include_str!("geom/grid.rs")),
    ("geom/mod.rs", include_str!("geom/mod.rs")),
    ("geom/plane.rs", include_str!("geom/plane.rs")),
    ("geom/predicates.rs", include_str!("geom/predicates.rs")),
    ("geom/testing.rs", include_str!("geom/testing.rs")),
    ("mesh/analysis.rs", include_str!("mesh/analysis.rs")),
    ("mesh/clean.rs", include_str!("mesh/clean.rs")),
    ("mesh/mod.rs", include_str!("mesh/mod.rs")),
    ("mesh/parse.rs", include_str!("mesh/parse.rs")),
    ("mesh/primitives.rs", include_str!("mesh/primitives.rs")),
    ("mesh/regularize.rs", include_str!("mesh/regularize.rs")),
    ("mesh/subdivide.rs", include_str!("mesh/subdivide.rs")),
    ("pipeline/mod.rs", include_str!("pipeline/mod.rs")),
    ("shell/collide.rs", include_str!("shell/collide.rs")),
    ("shell/fans.rs", include_str!("shell/fans.rs")),
    ("shell/mod.rs", include_str!("shell/mod.rs")),
    ("shell/normals.rs", include_str!("shell/normals.rs")),
    ("shell/steps.rs", include_str!("shell/steps.rs")),
];

/// A fingerprint of the code that builds shells: BLAKE3 of the crate
/// version and the sources listed in `SOURCES`. Any change to that code (a new build of a
/// changed checkout included) makes earlier files stale.
pub fn fingerprint() -> [u8; HASH] {
    static F: OnceLock<[u8; HASH]> = OnceLock::new();
    *F.get_or_init(|| {
        let mut h = blake3::Hasher::new_derive_key("shatter shell cache code v1");
        h.update(env!("CARGO_PKG_VERSION").as_bytes());
        for (name, text) in SOURCES {
            for part in [name.as_bytes(), text.as_bytes()] {
                h.update(&(part.len() as u64).to_le_bytes());
                h.update(part);
            }
        }
        *h.finalize().as_bytes()
    })
}

fn hex(b: &[u8]) -> String {
    b.iter().map(|x| format!("{x:02x}")).collect()
}

fn put_f64(w: &mut Vec<u8>, x: f64) {
    w.extend_from_slice(&x.to_bits().to_le_bytes());
}

fn put_len(w: &mut Vec<u8>, n: usize) {
    w.extend_from_slice(&(n as u64).to_le_bytes());
}

fn put_points(w: &mut Vec<u8>, ps: &[P3]) {
    put_len(w, ps.len());
    for p in ps {
        [p.x, p.y, p.z].into_iter().for_each(|x| put_f64(w, x));
    }
}

fn put_vectors(w: &mut Vec<u8>, vs: &[V3]) {
    put_len(w, vs.len());
    for v in vs {
        [v.x, v.y, v.z].into_iter().for_each(|x| put_f64(w, x));
    }
}

fn put_mesh(w: &mut Vec<u8>, m: &TriMesh) {
    put_points(w, &m.positions);
    put_len(w, m.triangles.len());
    m.triangles.iter().flatten().for_each(|i| w.extend_from_slice(&i.to_le_bytes()));
    put_len(w, m.colors.len());
    m.colors.iter().flatten().for_each(|c| w.extend_from_slice(&c.to_bits().to_le_bytes()));
}

/// The file of `shell` under `key`: header, payload, checksum.
fn encode(shell: &Shell, key: &[u8; HASH]) -> Vec<u8> {
    let mut p = Vec::with_capacity(256 + shell.outer.positions.len() * 110);
    put_mesh(&mut p, &shell.outer);
    put_points(&mut p, &shell.inner);
    put_len(&mut p, shell.depth.len());
    shell.depth.iter().for_each(|&d| put_f64(&mut p, d));
    put_vectors(&mut p, &shell.normals);
    put_stats(&mut p, &shell.stats);
    let mut w = Vec::with_capacity(HEADER + p.len() + HASH);
    w.extend_from_slice(MAGIC);
    w.extend_from_slice(&FORMAT_VERSION.to_le_bytes());
    w.extend_from_slice(&fingerprint());
    w.extend_from_slice(key);
    put_len(&mut w, p.len());
    w.extend_from_slice(&p);
    let sum = blake3::hash(&w);
    w.extend_from_slice(sum.as_bytes());
    w
}

fn put_stats(w: &mut Vec<u8>, s: &ShellStats) {
    // Every field, by destructuring (`cached` is the reader's to set).
    let ShellStats {
        algorithm,
        thickness,
        iterations,
        passes,
        broad_pairs,
        exact_tests,
        collisions,
        collision_kinds,
        rejected_moves,
        stopped_vertices,
        mean_depth,
        min_depth,
        max_depth,
        full_depth_fraction,
        zero_depth_vertices,
        degenerate_elements,
        non_manifold_edges,
        input_intersecting_elements,
        timings,
        cached: _,
    } = s;
    put_len(w, algorithm.len());
    w.extend_from_slice(algorithm.as_bytes());
    put_f64(w, *thickness);
    w.extend_from_slice(&iterations.to_le_bytes());
    w.extend_from_slice(&passes.to_le_bytes());
    for c in [*broad_pairs, *exact_tests, *collisions].iter().chain(collision_kinds).chain([rejected_moves]) {
        w.extend_from_slice(&c.to_le_bytes());
    }
    put_len(w, *stopped_vertices);
    for x in [*mean_depth, *min_depth, *max_depth, *full_depth_fraction] {
        put_f64(w, x);
    }
    for n in [*zero_depth_vertices, *degenerate_elements, *non_manifold_edges, *input_intersecting_elements] {
        put_len(w, n);
    }
    let ShellTimings { normals_s, steps_s, broad_phase_s, propagation_s, report_s, total_s } = timings;
    for x in [*normals_s, *steps_s, *broad_phase_s, *propagation_s, *report_s, *total_s] {
        put_f64(w, x);
    }
}

/// A bounds-checked little-endian reader.
struct Reader<'a> {
    b: &'a [u8],
    at: usize,
}

impl<'a> Reader<'a> {
    fn take(&mut self, n: usize) -> Result<&'a [u8], String> {
        let end = self.at.checked_add(n).filter(|&e| e <= self.b.len());
        let end =
            end.ok_or_else(|| format!("payload ends at byte {} of {} needed", self.b.len(), self.at + n))?;
        let s = &self.b[self.at..end];
        self.at = end;
        Ok(s)
    }

    fn array<const N: usize>(&mut self) -> Result<[u8; N], String> {
        let mut a = [0u8; N];
        a.copy_from_slice(self.take(N)?);
        Ok(a)
    }

    fn u32(&mut self) -> Result<u32, String> {
        Ok(u32::from_le_bytes(self.array()?))
    }

    fn u64(&mut self) -> Result<u64, String> {
        Ok(u64::from_le_bytes(self.array()?))
    }

    fn f64(&mut self) -> Result<f64, String> {
        Ok(f64::from_bits(self.u64()?))
    }

    fn usize(&mut self) -> Result<usize, String> {
        let n = self.u64()?;
        usize::try_from(n).map_err(|_| format!("count {n} out of range"))
    }

    /// A count of items of `size` bytes each that must fit in what is left.
    fn count(&mut self, size: usize) -> Result<usize, String> {
        let n = self.usize()?;
        if n.checked_mul(size).is_none_or(|b| b > self.b.len() - self.at) {
            return Err(format!("{n} items of {size} bytes do not fit in the payload"));
        }
        Ok(n)
    }

    fn points(&mut self) -> Result<Vec<P3>, String> {
        let n = self.count(24)?;
        (0..n).map(|_| Ok(P3::new(self.f64()?, self.f64()?, self.f64()?))).collect()
    }

    fn vectors(&mut self) -> Result<Vec<V3>, String> {
        let n = self.count(24)?;
        (0..n).map(|_| Ok(V3::new(self.f64()?, self.f64()?, self.f64()?))).collect()
    }

    fn mesh(&mut self) -> Result<TriMesh, String> {
        let positions = self.points()?;
        let nt = self.count(12)?;
        let triangles =
            (0..nt).map(|_| Ok([self.u32()?, self.u32()?, self.u32()?])).collect::<Result<_, String>>()?;
        let nc = self.count(16)?;
        let colors = (0..nc)
            .map(|_| {
                let mut c = [0f32; 4];
                for x in &mut c {
                    *x = f32::from_bits(self.u32()?);
                }
                Ok(c)
            })
            .collect::<Result<_, String>>()?;
        Ok(TriMesh { positions, triangles, colors })
    }

    fn stats(&mut self) -> Result<ShellStats, String> {
        let n = self.count(1)?;
        let algorithm =
            String::from_utf8(self.take(n)?.to_vec()).map_err(|_| "algorithm name is not UTF-8")?;
        let thickness = self.f64()?;
        let (iterations, passes) = (self.u32()?, self.u32()?);
        let (broad_pairs, exact_tests, collisions) = (self.u64()?, self.u64()?, self.u64()?);
        let mut collision_kinds = [0u64; 5];
        for k in &mut collision_kinds {
            *k = self.u64()?;
        }
        let rejected_moves = self.u64()?;
        let stopped_vertices = self.usize()?;
        let (mean_depth, min_depth, max_depth, full_depth_fraction) =
            (self.f64()?, self.f64()?, self.f64()?, self.f64()?);
        let (zero_depth_vertices, degenerate_elements, non_manifold_edges, input_intersecting_elements) =
            (self.usize()?, self.usize()?, self.usize()?, self.usize()?);
        let timings = ShellTimings {
            normals_s: self.f64()?,
            steps_s: self.f64()?,
            broad_phase_s: self.f64()?,
            propagation_s: self.f64()?,
            report_s: self.f64()?,
            total_s: self.f64()?,
        };
        Ok(ShellStats {
            algorithm,
            thickness,
            iterations,
            passes,
            broad_pairs,
            exact_tests,
            collisions,
            collision_kinds,
            rejected_moves,
            stopped_vertices,
            mean_depth,
            min_depth,
            max_depth,
            full_depth_fraction,
            zero_depth_vertices,
            degenerate_elements,
            non_manifold_edges,
            input_intersecting_elements,
            timings,
            cached: false,
        })
    }
}

/// The shell in the file `bytes` (read from `path`) if it is intact, of
/// this format and code, and made for `key`.
fn decode(bytes: &[u8], key: &[u8; HASH], path: &Path) -> Result<Shell, CacheError> {
    let corrupt = |what: String| CacheError::Corrupt { path: path.to_path_buf(), what };
    let stale = |what: String| CacheError::Stale { path: path.to_path_buf(), what };
    if bytes.len() < HEADER + HASH || &bytes[..8] != MAGIC {
        return Err(corrupt(format!("not a shell cache file ({} bytes)", bytes.len())));
    }
    let (body, sum) = bytes.split_at(bytes.len() - HASH);
    if blake3::hash(body).as_bytes() != sum {
        return Err(corrupt("checksum mismatch".into()));
    }
    let mut r = Reader { b: body, at: 8 };
    let version = r.u32().map_err(corrupt)?;
    if version != FORMAT_VERSION {
        return Err(stale(format!("format version {version}, this shatter writes {FORMAT_VERSION}")));
    }
    if r.array::<HASH>().map_err(corrupt)? != fingerprint() {
        return Err(stale("written by other shell code (another build of shatter)".into()));
    }
    if &r.array::<HASH>().map_err(corrupt)? != key {
        return Err(corrupt("made for another mesh or other parameters".into()));
    }
    let len = r.usize().map_err(corrupt)?;
    if len != body.len() - HEADER {
        return Err(corrupt(format!("payload of {} bytes, header says {len}", body.len() - HEADER)));
    }
    let shell = (|| -> Result<Shell, String> {
        let outer = r.mesh()?;
        let inner = r.points()?;
        let n = r.count(8)?;
        let depth = (0..n).map(|_| r.f64()).collect::<Result<Vec<_>, _>>()?;
        let normals = r.vectors()?;
        let stats = r.stats()?;
        if r.at != body.len() {
            return Err(format!("{} bytes after the shell", body.len() - r.at));
        }
        let nv = outer.positions.len();
        if inner.len() != nv || depth.len() != nv || normals.len() != nv {
            return Err(format!(
                "{nv} vertices but {} inner, {} depths, {} normals",
                inner.len(),
                depth.len(),
                normals.len()
            ));
        }
        if let Some(t) = outer.triangles.iter().position(|t| t.iter().any(|&v| v as usize >= nv)) {
            return Err(format!("triangle {t} refers past {nv} vertices"));
        }
        if !outer.colors.is_empty() && outer.colors.len() != outer.triangles.len() {
            return Err(format!("{} colours for {} triangles", outer.colors.len(), outer.triangles.len()));
        }
        Ok(Shell { outer, inner, depth, normals, stats })
    })()
    .map_err(corrupt)?;
    Ok(shell)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{mesh::primitives, pipeline::thick_shell};

    fn mesh() -> TriMesh {
        primitives::cuboid([0.1, 0.06, 0.02], &Default::default()).unwrap()
    }

    fn params() -> ShellParams {
        ShellParams { thickness: 0.004, ..Default::default() }
    }

    /// Shells equal bit for bit (timings and the cached flag aside).
    fn assert_same(a: &Shell, b: &Shell) {
        let bits = |ps: &[P3]| ps.iter().flat_map(|p| [p.x, p.y, p.z]).map(f64::to_bits).collect::<Vec<_>>();
        let vbits = |vs: &[V3]| vs.iter().flat_map(|v| [v.x, v.y, v.z]).map(f64::to_bits).collect::<Vec<_>>();
        assert_eq!(bits(&a.outer.positions), bits(&b.outer.positions));
        assert_eq!(a.outer.triangles, b.outer.triangles);
        assert_eq!(bits(&a.inner), bits(&b.inner));
        assert_eq!(vbits(&a.normals), vbits(&b.normals));
        let d = |s: &Shell| s.depth.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(d(a), d(b));
        let plain = |s: &Shell| ShellStats { timings: Default::default(), cached: false, ..s.stats.clone() };
        assert_eq!(plain(a), plain(b));
    }

    #[test]
    fn cache_second_build_hits_and_is_bit_identical() {
        let dir = tempfile::tempdir().unwrap();
        let store = DiskStore::new(dir.path());
        let (m, p) = (mesh(), params());
        let first = thick_shell(&m, Resolution::Auto, &p, &store).unwrap();
        assert!(!first.cached && !first.shell.stats.cached);
        assert_eq!(store.stats(), CacheStats { misses: 1, writes: 1, ..Default::default() });
        let second = thick_shell(&m, Resolution::Auto, &p, &store).unwrap();
        assert!(second.cached && second.shell.stats.cached && second.preprocess_s == 0.0);
        assert_eq!(store.stats().hits, 1);
        assert_same(&first.shell, &second.shell);
        // The timings are those of the build that stored it.
        assert_eq!(first.shell.stats.timings, second.shell.stats.timings);
        // Without a store, the same shell.
        let none = thick_shell(&m, Resolution::Auto, &p, &NoStore).unwrap();
        assert_same(&none.shell, &second.shell);
        // No temporary file is left.
        let names: Vec<_> =
            std::fs::read_dir(dir.path().join("shells")).unwrap().map(|e| e.unwrap().file_name()).collect();
        assert_eq!(names.len(), 1, "{names:?}");
    }

    #[test]
    fn cache_corrupt_files_are_detected_and_rebuilt() {
        let dir = tempfile::tempdir().unwrap();
        let store = DiskStore::new(dir.path());
        let (m, p) = (mesh(), params());
        let q = ShellQuery { mesh: &m, resolution: Resolution::Input, params: &p };
        let built = thick_shell(&m, Resolution::Input, &p, &store).unwrap().shell;
        let path = store.path(&q);
        let good = std::fs::read(&path).unwrap();
        let damaged: Vec<(&str, Vec<u8>)> = vec![
            ("a flipped byte in the payload", {
                let mut b = good.clone();
                b[HEADER + 100] ^= 0x10;
                b
            }),
            ("a flipped byte in the checksum", {
                let mut b = good.clone();
                *b.last_mut().unwrap() ^= 1;
                b
            }),
            ("truncated", good[..good.len() / 2].to_vec()),
            ("truncated to the header", good[..HEADER - 3].to_vec()),
            ("empty", vec![]),
        ];
        for (i, (what, bytes)) in damaged.into_iter().enumerate() {
            std::fs::write(&path, bytes).unwrap();
            let e = store.load(&q).unwrap_err();
            assert!(matches!(e, CacheError::Corrupt { .. }), "{what}: {e}");
            let again = thick_shell(&m, Resolution::Input, &p, &store).unwrap();
            assert!(!again.cached, "{what}");
            assert_same(&built, &again.shell);
            assert_eq!(store.stats().invalid, i as u64 + 1, "{what}");
            // Rebuilt and overwritten: the file is whole again.
            assert_eq!(std::fs::read(&path).unwrap().len(), good.len(), "{what}");
            assert!(thick_shell(&m, Resolution::Input, &p, &store).unwrap().cached, "{what}");
        }
    }

    #[test]
    fn cache_other_versions_and_keys_are_stale_or_corrupt() {
        let dir = tempfile::tempdir().unwrap();
        let store = DiskStore::new(dir.path());
        let (m, p) = (mesh(), params());
        let q = ShellQuery { mesh: &m, resolution: Resolution::Input, params: &p };
        let shell = thick_shell(&m, Resolution::Input, &p, &store).unwrap().shell;
        let path = store.path(&q);
        // A whole file (good checksum) of another format version.
        let reseal = |mut b: Vec<u8>| {
            b.truncate(b.len() - HASH);
            let s = blake3::hash(&b);
            b.extend_from_slice(s.as_bytes());
            b
        };
        let mut b = encode(&shell, &key(&q));
        b[8..12].copy_from_slice(&(FORMAT_VERSION + 1).to_le_bytes());
        std::fs::write(&path, reseal(b)).unwrap();
        assert!(matches!(store.load(&q), Err(CacheError::Stale { .. })));
        // Other shell code.
        let mut b = encode(&shell, &key(&q));
        b[12] ^= 1;
        std::fs::write(&path, reseal(b)).unwrap();
        let e = store.load(&q).unwrap_err();
        assert!(e.to_string().contains("other shell code"), "{e}");
        // Another key's file under this name.
        let other = ShellParams { thickness: 0.003, ..p.clone() };
        let oq = ShellQuery { params: &other, ..q };
        std::fs::write(&path, encode(&shell, &key(&oq))).unwrap();
        assert!(matches!(store.load(&q), Err(CacheError::Corrupt { .. })));
        // A version change is rebuilt and overwritten in place.
        assert!(!thick_shell(&m, Resolution::Input, &p, &store).unwrap().cached);
        assert!(store.load(&q).unwrap().is_some());
    }

    #[test]
    fn cache_changed_parameters_or_mesh_miss() {
        let dir = tempfile::tempdir().unwrap();
        let store = DiskStore::new(dir.path());
        let (m, p) = (mesh(), params());
        thick_shell(&m, Resolution::Auto, &p, &store).unwrap();
        let mut moved = m.clone();
        moved.positions[0].x = f64::from_bits(moved.positions[0].x.to_bits() + 1);
        let mut colored = m.clone();
        colored.colors = vec![[1.0, 0.0, 0.0, 1.0]; m.triangles.len()];
        let variants: Vec<(&str, TriMesh, Resolution, ShellParams)> = vec![
            ("thickness", m.clone(), Resolution::Auto, ShellParams { thickness: 0.0041, ..p.clone() }),
            ("iterations", m.clone(), Resolution::Auto, ShellParams { iterations: 4, ..p.clone() }),
            (
                "broad phase",
                m.clone(),
                Resolution::Auto,
                ShellParams { broad_phase: BroadPhase::Grid, ..p.clone() },
            ),
            (
                "max depth",
                m.clone(),
                Resolution::Input,
                ShellParams { max_depth: vec![0.002; m.positions.len()], ..p.clone() },
            ),
            ("resolution", m.clone(), Resolution::MaxEdge(0.02), p.clone()),
            ("no preprocessing", m.clone(), Resolution::Input, p.clone()),
            ("one ulp of one vertex", moved, Resolution::Auto, p.clone()),
            ("colours", colored, Resolution::Auto, p.clone()),
        ];
        // Every key differs from every other (and from the first build's).
        let mut keys = vec![key(&ShellQuery { mesh: &m, resolution: Resolution::Auto, params: &p })];
        for (what, vm, r, vp) in &variants {
            let q = ShellQuery { mesh: vm, resolution: *r, params: vp };
            assert!(!keys.contains(&key(&q)), "{what}");
            keys.push(key(&q));
            let before = store.stats().misses;
            let t = thick_shell(vm, *r, vp, &store).unwrap();
            assert!(!t.cached, "{what}");
            assert_eq!(store.stats().misses, before + 1, "{what}");
        }
        assert_eq!(store.stats().hits, 0);
    }

    #[test]
    fn cache_unwritable_directory_warns_and_still_works() {
        let dir = tempfile::tempdir().unwrap();
        // A file where the directory should be: fails even for root.
        let blocked = dir.path().join("not-a-dir");
        std::fs::write(&blocked, b"x").unwrap();
        let store = DiskStore::new(&blocked);
        let (m, p) = (mesh(), params());
        let a = thick_shell(&m, Resolution::Auto, &p, &store).unwrap();
        let b = thick_shell(&m, Resolution::Auto, &p, &store).unwrap();
        assert!(!a.cached && !b.cached);
        assert_same(&a.shell, &b.shell);
        let s = store.stats();
        assert_eq!((s.writes, s.write_errors, s.hits), (0, 2, 0), "{s:?}");
        let q = ShellQuery { mesh: &m, resolution: Resolution::Auto, params: &p };
        assert!(matches!(store.save(&q, &a.shell), Err(CacheError::Io { .. })));
    }

    #[test]
    fn cache_directory_follows_env_then_config_then_xdg() {
        let env = |pairs: &'static [(&'static str, &'static str)]| {
            move |k: &str| pairs.iter().find(|(n, _)| *n == k).map(|(_, v)| std::ffi::OsString::from(v))
        };
        let base = Path::new("/etc/shatter");
        let c = CacheConfig::default();
        let with_dir = CacheConfig { dir: Some("cache".into()), ..c.clone() };
        let all = env(&[("SHATTER_CACHE_DIR", "/x"), ("XDG_CACHE_HOME", "/xdg"), ("HOME", "/home/u")]);
        assert_eq!(dir_from(&with_dir, base, &all), Some(PathBuf::from("/x")));
        let no_env = env(&[("SHATTER_CACHE_DIR", ""), ("XDG_CACHE_HOME", "/xdg"), ("HOME", "/home/u")]);
        assert_eq!(dir_from(&with_dir, base, &no_env), Some(PathBuf::from("/etc/shatter/cache")));
        assert_eq!(dir_from(&c, base, &no_env), Some(PathBuf::from("/xdg/shatter")));
        let rel_xdg = env(&[("XDG_CACHE_HOME", "rel"), ("HOME", "/home/u")]);
        assert_eq!(dir_from(&c, base, &rel_xdg), Some(PathBuf::from("/home/u/.cache/shatter")));
        assert_eq!(dir_from(&c, base, &env(&[])), None);
    }

    #[test]
    fn cache_fingerprint_covers_every_shell_source() {
        let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
        let mut files = vec!["pipeline/mod.rs".to_string()];
        for d in ["geom", "mesh", "shell"] {
            for e in std::fs::read_dir(src.join(d)).unwrap() {
                let name = e.unwrap().file_name().into_string().unwrap();
                if name.ends_with(".rs") {
                    files.push(format!("{d}/{name}"));
                }
            }
        }
        files.sort();
        let listed: Vec<String> = SOURCES.iter().map(|(n, _)| n.to_string()).collect();
        assert_eq!(listed, files, "cache::SOURCES must list every file of geom, mesh and shell");
    }
}
