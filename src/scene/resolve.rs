//! Mesh URI resolution, without ROS: `package://`, `file://`, absolute and
//! relative paths.
//!
//! `package://PKG/rest` is looked up, in order:
//! 1. `AMENT_PREFIX_PATH`: a prefix holds PKG if
//!    `PREFIX/share/ament_index/resource_index/packages/PKG` exists; the
//!    package root is `PREFIX/share/PKG`.
//! 2. `ROS_PACKAGE_PATH`: a directory that is PKG itself (its `package.xml`
//!    names PKG), or holds `PKG/package.xml`, directly or one level down.
//! 3. The explicit map: the config's `packages` and `--package PKG=DIR`.
//! 4. A `package.xml` naming PKG in the URDF file's directory or one of its
//!    ancestors (a description package used in place).
//! 5. `shatter` itself: this crate's source directory, so the bundled scene
//!    works standalone.

use std::{
    collections::BTreeMap,
    ffi::OsString,
    path::{Path, PathBuf},
};

/// Resolves mesh URIs. Built once per scene; holds the search paths.
#[derive(Debug, Clone, Default)]
pub struct Resolver {
    ament_prefixes: Vec<PathBuf>,
    ros_package_path: Vec<PathBuf>,
    explicit: BTreeMap<String, PathBuf>,
    base_dir: PathBuf,
}

/// Why a URI did not resolve.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Unresolved {
    /// No search location has the package.
    UnknownPackage(String),
    /// The URI's scheme is not one we read.
    UnsupportedScheme(String),
    /// The URI is malformed (e.g. `package://` with no package name).
    Malformed(String),
}

impl std::fmt::Display for Unresolved {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Unresolved::UnknownPackage(p) => write!(
                f,
                "package '{p}' not found in AMENT_PREFIX_PATH, ROS_PACKAGE_PATH or the package map (add --package {p}=DIR)"
            ),
            Unresolved::UnsupportedScheme(s) => write!(f, "unsupported URI scheme '{s}://'"),
            Unresolved::Malformed(m) => write!(f, "malformed URI: {m}"),
        }
    }
}

fn split_env(v: Option<OsString>) -> Vec<PathBuf> {
    v.map(|v| std::env::split_paths(&v).filter(|p| !p.as_os_str().is_empty()).collect()).unwrap_or_default()
}

impl Resolver {
    /// A resolver reading `AMENT_PREFIX_PATH` and `ROS_PACKAGE_PATH` from the
    /// environment, with the explicit `map`, for a URDF in `base_dir`.
    pub fn from_env(map: &BTreeMap<String, PathBuf>, base_dir: &Path) -> Resolver {
        Resolver::new(
            split_env(std::env::var_os("AMENT_PREFIX_PATH")),
            split_env(std::env::var_os("ROS_PACKAGE_PATH")),
            map.clone(),
            base_dir,
        )
    }

    /// A resolver with explicit search paths (for tests and embedding).
    pub fn new(
        ament_prefixes: Vec<PathBuf>,
        ros_package_path: Vec<PathBuf>,
        explicit: BTreeMap<String, PathBuf>,
        base_dir: &Path,
    ) -> Resolver {
        Resolver { ament_prefixes, ros_package_path, explicit, base_dir: base_dir.to_path_buf() }
    }

    /// The root directory of package `pkg`.
    pub fn package_root(&self, pkg: &str) -> Option<PathBuf> {
        for prefix in &self.ament_prefixes {
            let marker = prefix.join("share/ament_index/resource_index/packages").join(pkg);
            if marker.exists() {
                return Some(prefix.join("share").join(pkg));
            }
        }
        for dir in &self.ros_package_path {
            if package_xml_names(&dir.join("package.xml"), pkg) {
                return Some(dir.clone());
            }
            let direct = dir.join(pkg);
            if direct.join("package.xml").is_file() {
                return Some(direct);
            }
            if let Ok(rd) = std::fs::read_dir(dir) {
                let mut subs: Vec<PathBuf> = rd.filter_map(|e| e.ok()).map(|e| e.path()).collect();
                subs.sort();
                for s in subs {
                    let cand = s.join(pkg);
                    if s.is_dir() && cand.join("package.xml").is_file() {
                        return Some(cand);
                    }
                }
            }
        }
        if let Some(d) = self.explicit.get(pkg) {
            return Some(d.clone());
        }
        let mut dir = Some(self.base_dir.as_path());
        while let Some(d) = dir {
            if package_xml_names(&d.join("package.xml"), pkg) {
                return Some(d.to_path_buf());
            }
            dir = d.parent();
        }
        if pkg == "shatter" {
            return Some(PathBuf::from(env!("CARGO_MANIFEST_DIR")));
        }
        None
    }

    /// The file a URI names. Relative paths resolve against the URDF's directory.
    pub fn resolve(&self, uri: &str) -> Result<PathBuf, Unresolved> {
        if let Some(rest) = uri.strip_prefix("package://") {
            let (pkg, path) = rest.split_once('/').unwrap_or((rest, ""));
            if pkg.is_empty() {
                return Err(Unresolved::Malformed(format!("'{uri}' names no package")));
            }
            let root = self.package_root(pkg).ok_or_else(|| Unresolved::UnknownPackage(pkg.into()))?;
            return Ok(root.join(percent_decode(path)));
        }
        if let Some(rest) = uri.strip_prefix("file://") {
            // file:///abs/path, or file://localhost/abs/path.
            let rest = rest.strip_prefix("localhost").unwrap_or(rest);
            let p = PathBuf::from(percent_decode(rest));
            return Ok(if p.is_absolute() { p } else { self.base_dir.join(p) });
        }
        if let Some((scheme, _)) = uri.split_once("://") {
            if !scheme.is_empty() && scheme.chars().all(|c| c.is_ascii_alphanumeric() || "+-.".contains(c)) {
                return Err(Unresolved::UnsupportedScheme(scheme.into()));
            }
        }
        let p = PathBuf::from(uri);
        Ok(if p.is_absolute() { p } else { self.base_dir.join(p) })
    }
}

/// Whether the `package.xml` at `path` declares `<name>pkg</name>`.
fn package_xml_names(path: &Path, pkg: &str) -> bool {
    let Ok(text) = std::fs::read_to_string(path) else {
        return false;
    };
    let Ok(doc) = roxmltree::Document::parse(&text) else {
        return false;
    };
    doc.root_element()
        .children()
        .find(|n| n.has_tag_name("name"))
        .and_then(|n| n.text())
        .is_some_and(|t| t.trim() == pkg)
}

/// Decodes `%XX` escapes; malformed escapes are kept as they are.
fn percent_decode(s: &str) -> String {
    let b = s.as_bytes();
    let mut out = Vec::with_capacity(b.len());
    let mut i = 0;
    while i < b.len() {
        if b[i] == b'%' && i + 2 < b.len() {
            let hex = |c: u8| (c as char).to_digit(16);
            if let (Some(h), Some(l)) = (hex(b[i + 1]), hex(b[i + 2])) {
                out.push((h * 16 + l) as u8);
                i += 3;
                continue;
            }
        }
        out.push(b[i]);
        i += 1;
    }
    String::from_utf8_lossy(&out).into_owned()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn schemes() {
        let r = Resolver::new(vec![], vec![], BTreeMap::new(), Path::new("/base"));
        assert_eq!(r.resolve("meshes/a.stl").unwrap(), PathBuf::from("/base/meshes/a.stl"));
        assert_eq!(r.resolve("/abs/a.stl").unwrap(), PathBuf::from("/abs/a.stl"));
        assert_eq!(r.resolve("file:///abs/my%20a.stl").unwrap(), PathBuf::from("/abs/my a.stl"));
        assert_eq!(
            r.resolve("http://example/a.stl").unwrap_err(),
            Unresolved::UnsupportedScheme("http".into())
        );
        assert!(matches!(r.resolve("package:///a.stl"), Err(Unresolved::Malformed(_))));
        assert_eq!(r.resolve("package://nope/a.stl").unwrap_err(), Unresolved::UnknownPackage("nope".into()));
    }

    #[test]
    fn percent() {
        assert_eq!(percent_decode("a%20b%2"), "a b%2");
        assert_eq!(percent_decode("%41"), "A");
        assert_eq!(percent_decode("%é1"), "%é1");
    }
}
