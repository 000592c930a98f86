//! User-facing configuration (`config/shatter.yaml`) and the materials table
//! (`config/materials.yaml`).
//!
//! Both files are compiled into the binary as defaults; a user's files
//! override them key by key. Unknown keys are errors, with the file and line.

mod materials;

pub use materials::{Behaviour, Material, Materials};

use std::{
    collections::BTreeMap,
    path::{Path, PathBuf},
};

use serde::{Deserialize, Serialize};

use crate::mesh::{primitives::Tessellation, MeshOptions};

/// The built-in `config/shatter.yaml`.
pub const DEFAULT_CONFIG: &str = include_str!("../../config/shatter.yaml");

/// Everything the configuration can refuse.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("{}: cannot read: {source}", path.display())]
    Read {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// The YAML does not parse or does not fit the schema.
    #[error("{file}: {message}")]
    Parse {
        /// The file (or "built-in config").
        file: String,
        /// What the parser said, with line and column.
        message: String,
    },
    /// A value is out of range.
    #[error("{file}: {key}: {message}")]
    Invalid {
        /// The file.
        file: String,
        /// The key, dotted.
        key: String,
        /// What is wrong.
        message: String,
    },
    /// A material name is not in the table.
    #[error("unknown material '{name}'{context}; known: {known}")]
    UnknownMaterial {
        /// The name asked for.
        name: String,
        /// Where it was asked for, e.g. " for link 'vase'".
        context: String,
        /// Comma-separated known names.
        known: String,
    },
    /// A glob pattern under `links` does not compile.
    #[error("{file}: links: bad pattern '{pattern}': {message}")]
    Pattern {
        /// The file.
        file: String,
        /// The pattern.
        pattern: String,
        /// Why.
        message: String,
    },
}

/// A pose: translation (m) and roll-pitch-yaw (rad), URDF conventions.
#[derive(Debug, Clone, Copy, PartialEq, Default, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct PoseConfig {
    /// Translation, m.
    pub xyz: [f64; 3],
    /// Fixed-axis roll, pitch, yaw about x, y, z, rad.
    pub rpy: [f64; 3],
}

impl PoseConfig {
    /// As an isometry.
    pub fn isometry(&self) -> nalgebra::Isometry3<f64> {
        crate::scene::pose_from_xyz_rpy(self.xyz, self.rpy)
    }
}

/// How one breakable link (or pattern of links) is made.
#[derive(Debug, Clone, PartialEq, Default, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct LinkConfig {
    /// Material name; `None`: `default_material`.
    #[serde(default)]
    pub material: Option<String>,
    /// Shell thickness, m; `None`: the material's default thickness.
    #[serde(default)]
    pub thickness: Option<f64>,
}

/// The whole configuration. See `config/shatter.yaml` for every key.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct Config {
    /// Material for bare meshes and breakable links that name none.
    pub default_material: String,
    /// Extra materials file, relative to the config file's directory.
    pub materials_file: Option<PathBuf>,
    /// Pose of the whole scene in the world frame.
    pub world_pose: PoseConfig,
    /// Explicit package name -> directory map for `package://` URIs.
    pub packages: BTreeMap<String, PathBuf>,
    /// Skip links with unresolvable meshes (warning) instead of failing.
    pub skip_missing: bool,
    /// Breakable links by name or glob pattern.
    pub links: BTreeMap<String, LinkConfig>,
    /// Mesh cleaning options.
    pub mesh: MeshOptions,
    /// Primitive tessellation.
    pub tessellation: Tessellation,
    /// The simulation of `shatter node`, `demo` and `replay`: step, input
    /// bounds, publishing periods, the world (rigid stage, fracture window).
    /// Every key is also a ROS parameter of the node (dotted name).
    pub session: crate::session::SessionParams,
    /// The on-disk thick-shell cache (on, or off; its directory).
    pub cache: crate::cache::CacheConfig,
    /// Directory relative paths in this config resolve against.
    #[serde(skip)]
    pub base_dir: PathBuf,
    /// The materials table (built-in plus `materials_file`).
    #[serde(skip)]
    pub materials: Materials,
}

impl Default for Config {
    fn default() -> Self {
        Config {
            default_material: "porcelain".into(),
            materials_file: None,
            world_pose: PoseConfig::default(),
            packages: BTreeMap::new(),
            skip_missing: false,
            links: BTreeMap::new(),
            mesh: MeshOptions::default(),
            tessellation: Tessellation::default(),
            session: Default::default(),
            cache: Default::default(),
            base_dir: PathBuf::from("."),
            materials: Materials::builtin(),
        }
    }
}

/// Lays `top` over `base`: mappings key by key (recursively), anything else
/// replaced.
fn overlay(base: &mut serde_yaml_ng::Value, top: serde_yaml_ng::Value) {
    use serde_yaml_ng::Value;
    match (base, top) {
        (Value::Mapping(b), Value::Mapping(t)) => {
            for (k, v) in t {
                match b.get_mut(&k) {
                    Some(slot) => overlay(slot, v),
                    None => {
                        b.insert(k, v);
                    }
                }
            }
        }
        (b, t) => *b = t,
    }
}

impl Config {
    /// The built-in configuration (`config/shatter.yaml`, compiled in).
    pub fn builtin() -> Config {
        Self::from_yaml("built-in config", DEFAULT_CONFIG, PathBuf::from("."))
            .expect("the built-in config parses")
    }

    /// Loads the YAML file at `path`; keys it omits keep their defaults.
    pub fn load(path: &Path) -> Result<Config, ConfigError> {
        let text = std::fs::read_to_string(path)
            .map_err(|source| ConfigError::Read { path: path.to_path_buf(), source })?;
        let base = path.parent().unwrap_or(Path::new(".")).to_path_buf();
        Self::from_yaml(&path.display().to_string(), &text, base)
    }

    /// Parses `text` (named `file` in errors); omitted keys keep their
    /// defaults, unknown keys are errors with their line and column.
    pub fn from_yaml(file: &str, text: &str, base_dir: PathBuf) -> Result<Config, ConfigError> {
        let parse =
            |e: serde_yaml_ng::Error| ConfigError::Parse { file: file.into(), message: e.to_string() };
        let value: serde_yaml_ng::Value = serde_yaml_ng::from_str(text).map_err(parse)?;
        let mut cfg: Config = if value.is_null() {
            Config::default()
        } else {
            // Parsed from the text first, for errors with their line and column.
            let _: Config = serde_yaml_ng::from_str(text).map_err(parse)?;
            // Then laid over the defaults key by key, so an omitted key keeps
            // the default of the struct it is in, at every depth (a section's
            // own `Default` can differ from its enclosing struct's: the
            // world's setup breaks in large-fragment mode, a bare `Setup` in
            // coarse mode).
            let mut merged = serde_yaml_ng::to_value(Config::default()).map_err(parse)?;
            overlay(&mut merged, value);
            serde_yaml_ng::from_value(merged).map_err(parse)?
        };
        cfg.base_dir = base_dir;
        cfg.materials = Materials::builtin();
        if let Some(extra) = &cfg.materials_file {
            let p = cfg.resolve(extra);
            cfg.materials.extend_from_file(&p)?;
        }
        cfg.validate(file)?;
        Ok(cfg)
    }

    /// A path from this config, resolved against its directory.
    pub fn resolve(&self, p: &Path) -> PathBuf {
        if p.is_absolute() {
            p.to_path_buf()
        } else {
            self.base_dir.join(p)
        }
    }

    fn validate(&self, file: &str) -> Result<(), ConfigError> {
        let inv =
            |key: &str, message: String| ConfigError::Invalid { file: file.into(), key: key.into(), message };
        self.materials.get(&self.default_material, " (config key default_material)")?;
        self.session.validate().map_err(|m| inv("session", m))?;
        for (pat, lc) in &self.links {
            if let Some(m) = &lc.material {
                self.materials.get(m, &format!(" (config links.{pat})"))?;
            }
            if let Some(t) = lc.thickness {
                if !(t.is_finite() && t > 0.0) {
                    return Err(inv(
                        &format!("links.{pat}.thickness"),
                        format!("must be a positive length in m, got {t}"),
                    ));
                }
            }
            globset::Glob::new(pat).map_err(|e| ConfigError::Pattern {
                file: file.into(),
                pattern: pat.clone(),
                message: e.kind().to_string(),
            })?;
        }
        let w = &self.mesh.clean.weld_tolerance;
        if !(w.is_finite() && *w >= 0.0 && *w < 0.1) {
            return Err(inv("mesh.weld_tolerance", format!("must be in [0, 0.1), got {w}")));
        }
        if let Some(l) = self.mesh.max_edge_length {
            if !(l.is_finite() && l > 0.0) {
                return Err(inv("mesh.max_edge_length", format!("must be a positive length in m, got {l}")));
            }
        }
        if self.tessellation.segments < 3 || self.tessellation.segments > 4096 {
            return Err(inv(
                "tessellation.segments",
                format!("must be in 3..=4096, got {}", self.tessellation.segments),
            ));
        }
        if self.tessellation.sphere_subdivisions > 7 {
            return Err(inv("tessellation.sphere_subdivisions", "must be at most 7".into()));
        }
        for v in self.world_pose.xyz.iter().chain(&self.world_pose.rpy) {
            if !v.is_finite() {
                return Err(inv("world_pose", "values must be finite".into()));
            }
        }
        Ok(())
    }

    /// The breakable settings for link `name` from the `links` patterns:
    /// an exact name wins over patterns; among patterns, the first in
    /// lexicographic order that matches.
    pub fn link(&self, name: &str) -> Option<&LinkConfig> {
        if let Some(c) = self.links.get(name) {
            return Some(c);
        }
        self.links.iter().find_map(|(pat, c)| {
            globset::Glob::new(pat).ok().filter(|g| g.compile_matcher().is_match(name)).map(|_| c)
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shipped_yaml_documents_the_defaults() {
        assert_eq!(Config::builtin(), Config::default());
    }

    #[test]
    fn a_nested_key_keeps_the_defaults_of_the_sections_around_it() {
        // The world's setup breaks in large-fragment mode while a bare
        // Setup breaks in coarse mode: setting one springs key must not
        // switch the world to coarse.
        let c = Config::from_yaml(
            "t.yaml",
            "session:\n  world:\n    setup:\n      springs:\n        added_mass: 0.003\n",
            ".".into(),
        )
        .unwrap();
        let mut want = Config::default();
        want.session.world.setup.springs.added_mass = 0.003;
        assert_eq!(c, want);
        assert_eq!(c.session.world.setup.fracture.mode, crate::fracture::Mode::Large);
        // Errors still name the line.
        let e =
            Config::from_yaml("t.yaml", "session:\n  world:\n    setup:\n      sprongs: {}\n", ".".into())
                .unwrap_err();
        assert!(e.to_string().contains("line 4"), "{e}");
    }

    #[test]
    fn builtin_parses() {
        let c = Config::builtin();
        assert_eq!(c.default_material, "porcelain");
        assert!(c.materials.get("soda_lime_glass", "").is_ok());
    }

    #[test]
    fn overlay_and_patterns() {
        let c = Config::from_yaml(
            "t.yaml",
            "links:\n  vase_link: {material: porcelain, thickness: 0.003}\n  'glass_*': {material: soda_lime_glass}\nmesh: {weld_tolerance: 0.0}\n",
            ".".into(),
        )
        .unwrap();
        assert_eq!(c.link("glass_1").unwrap().material.as_deref(), Some("soda_lime_glass"));
        assert_eq!(c.link("vase_link").unwrap().thickness, Some(0.003));
        assert!(c.link("table").is_none());
        assert_eq!(c.mesh.clean.weld_tolerance, 0.0);
        assert!(c.mesh.find_self_intersections, "untouched keys keep their defaults");
    }

    #[test]
    fn errors_name_file_and_line() {
        let e = Config::from_yaml("t.yaml", "linkz: {}\n", ".".into()).unwrap_err();
        let s = e.to_string();
        assert!(s.starts_with("t.yaml:") && s.contains("linkz"), "{s}");
        let e = Config::from_yaml("t.yaml", "links: {a: {material: cheese}}\n", ".".into()).unwrap_err();
        assert!(e.to_string().contains("known: "), "{e}");
    }
}
