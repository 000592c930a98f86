//! ROS 2 command-line arguments (`--ros-args ...`), as rcl parses them, and
//! ROS name resolution (namespaces, `~`, remapping). ros2-client parses
//! neither. Pure: no ros2-client, no I/O except reading `--params-file`.
//!
//! Supported: `--ros-args` ... `[--]`; `-r`/`--remap [NODE:]FROM:=TO`
//! (with `__node:=NAME`, `__name:=NAME`, `__ns:=/NS`); `-p`/`--param
//! [NODE:]NAME:=VALUE` (VALUE in YAML: `1`, `0.5`, `true`, `text`,
//! `[1, 2]`); `--params-file FILE` (rcl's YAML layout: `NODE:` or `/**:`,
//! then `ros__parameters:`); `--log-level [NAME:=]LEVEL`; `-e`/`--enclave`,
//! `--enable-rosout-logs`, `--disable-rosout-logs`,
//! `--enable-stdout-logs`, `--disable-stdout-logs` and
//! `--disable-external-lib-logs` are accepted. Several `--ros-args` blocks
//! may follow each other.

use std::path::{Path, PathBuf};

/// A bad ROS argument or name.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ArgsError {
    /// An argument rcl would refuse.
    #[error("--ros-args: {0}")]
    Bad(String),
    /// A parameters file could not be read or parsed.
    #[error("--params-file {path}: {message}")]
    ParamsFile {
        /// The file.
        path: PathBuf,
        /// What is wrong (with the line where known).
        message: String,
    },
    /// A topic, node or namespace name is not a valid ROS name.
    #[error("invalid ROS name '{0}': {1}")]
    Name(String, String),
}

/// A parameter value, as ROS types them.
#[derive(Debug, Clone, PartialEq)]
pub enum Value {
    /// bool.
    Bool(bool),
    /// int64.
    Integer(i64),
    /// float64.
    Double(f64),
    /// string.
    String(String),
    /// Any array (kept as text; shatter declares none).
    Array(String),
}

impl Value {
    /// The value of YAML text `s` (rcl's rules: YAML scalars typed).
    pub fn parse(s: &str) -> Value {
        match serde_yaml_ng::from_str::<serde_yaml_ng::Value>(s) {
            Ok(v) => Value::from_yaml(&v).unwrap_or_else(|| Value::String(s.to_string())),
            Err(_) => Value::String(s.to_string()),
        }
    }

    fn from_yaml(v: &serde_yaml_ng::Value) -> Option<Value> {
        use serde_yaml_ng::Value as Y;
        Some(match v {
            Y::Bool(b) => Value::Bool(*b),
            Y::Number(n) if n.is_i64() => Value::Integer(n.as_i64()?),
            Y::Number(n) => Value::Double(n.as_f64()?),
            Y::String(s) => Value::String(s.clone()),
            Y::Sequence(_) => Value::Array(serde_yaml_ng::to_string(v).ok()?.trim().to_string()),
            _ => return None,
        })
    }

    /// As a float, for numbers (integers convert), else `None`.
    pub fn as_f64(&self) -> Option<f64> {
        match *self {
            Value::Integer(i) => Some(i as f64),
            Value::Double(d) => Some(d),
            _ => None,
        }
    }
}

/// What `--ros-args` said.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RosArgs {
    /// `__node:=` (or `__name:=`).
    pub node: Option<String>,
    /// `__ns:=`.
    pub namespace: Option<String>,
    /// Topic and service remappings (FROM, TO), in order; node-specific ones
    /// are kept only if they name this node (applied by [`RosArgs::names`]).
    pub remaps: Vec<(Option<String>, String, String)>,
    /// Parameters (node filter, name, value), in order: files first in
    /// command-line order, then `-p`; later ones win.
    pub params: Vec<(Option<String>, String, Value)>,
    /// `--log-level` values (`LEVEL` or `NAME:=LEVEL`).
    pub log_levels: Vec<String>,
    /// Arguments outside `--ros-args` blocks.
    pub rest: Vec<String>,
}

/// Parses the arguments after the program's own: `--ros-args` blocks, and
/// everything else in [`RosArgs::rest`].
pub fn parse(args: &[String]) -> Result<RosArgs, ArgsError> {
    let mut out = RosArgs::default();
    let (mut files, mut cli) = (vec![], vec![]);
    let mut i = 0;
    let mut ros = false;
    let need = |i: usize, what: &str| -> Result<String, ArgsError> {
        args.get(i + 1).cloned().ok_or_else(|| ArgsError::Bad(format!("{what} needs a value")))
    };
    while i < args.len() {
        let a = args[i].as_str();
        if a == "--ros-args" {
            ros = true;
        } else if !ros {
            out.rest.push(a.to_string());
        } else {
            match a {
                "--" => ros = false,
                "-r" | "--remap" => {
                    let v = need(i, a)?;
                    i += 1;
                    let (node, from, to) = split_rule(&v, a)?;
                    match from.as_str() {
                        "__node" | "__name" => {
                            if node.is_none() {
                                out.node = Some(to)
                            }
                        }
                        "__ns" => {
                            if node.is_none() {
                                out.namespace = Some(to)
                            }
                        }
                        _ => out.remaps.push((node, from, to)),
                    }
                }
                "-p" | "--param" => {
                    let v = need(i, a)?;
                    i += 1;
                    let (node, name, value) = split_rule(&v, a)?;
                    cli.push((node, name, Value::parse(&value)));
                }
                "--params-file" => {
                    let v = need(i, a)?;
                    i += 1;
                    files.extend(params_file(Path::new(&v))?);
                }
                "--log-level" => {
                    out.log_levels.push(need(i, a)?);
                    i += 1;
                }
                "-e" | "--enclave" => {
                    need(i, a)?;
                    i += 1;
                }
                "--enable-rosout-logs"
                | "--disable-rosout-logs"
                | "--enable-stdout-logs"
                | "--disable-stdout-logs"
                | "--disable-external-lib-logs" => {}
                other => return Err(ArgsError::Bad(format!("unknown ROS argument '{other}'"))),
            }
        }
        i += 1;
    }
    // Files first, then -p rules (which take precedence), as in rclcpp.
    out.params = files;
    out.params.extend(cli);
    if let Some(n) = &out.node {
        validate_base_name(n)?;
    }
    if let Some(ns) = &out.namespace {
        validate_namespace(ns)?;
    }
    Ok(out)
}

/// `[NODE:]FROM:=TO` into its parts.
fn split_rule(v: &str, flag: &str) -> Result<(Option<String>, String, String), ArgsError> {
    let (lhs, rhs) =
        v.split_once(":=").ok_or_else(|| ArgsError::Bad(format!("{flag} '{v}': expected FROM:=TO")))?;
    if lhs.is_empty() {
        return Err(ArgsError::Bad(format!("{flag} '{v}': empty name")));
    }
    // A node prefix is "node:" before a name that does not start with "/"
    // or "~" (rcl: `node_name:from:=to`).
    let (node, name) = match lhs.split_once(':') {
        Some((n, rest)) if !n.is_empty() && !n.contains('/') => (Some(n.to_string()), rest.to_string()),
        _ => (None, lhs.to_string()),
    };
    Ok((node, name, rhs.to_string()))
}

/// The parameters in an rcl parameters file, for every node the file names
/// (`/**` and `/**/` wildcards become `None`: every node).
fn params_file(path: &Path) -> Result<Vec<(Option<String>, String, Value)>, ArgsError> {
    let err = |message: String| ArgsError::ParamsFile { path: path.to_path_buf(), message };
    let text = std::fs::read_to_string(path).map_err(|e| err(e.to_string()))?;
    let doc: serde_yaml_ng::Value = serde_yaml_ng::from_str(&text).map_err(|e| err(e.to_string()))?;
    let top = doc.as_mapping().ok_or_else(|| err("expected a mapping of node names".into()))?;
    let mut out = vec![];
    for (k, v) in top {
        let key = k.as_str().ok_or_else(|| err("node names must be strings".into()))?;
        let node = match key.trim_start_matches('/') {
            "**" | "*" => None,
            n => Some(n.rsplit('/').next().unwrap_or(n).to_string()),
        };
        let params = v
            .get("ros__parameters")
            .and_then(|p| p.as_mapping())
            .ok_or_else(|| err(format!("'{key}' has no 'ros__parameters' mapping")))?;
        flatten(&node, "", params, &mut out).map_err(err)?;
    }
    Ok(out)
}

fn flatten(
    node: &Option<String>,
    prefix: &str,
    m: &serde_yaml_ng::Mapping,
    out: &mut Vec<(Option<String>, String, Value)>,
) -> Result<(), String> {
    for (k, v) in m {
        let k = k.as_str().ok_or("parameter names must be strings")?;
        let name = if prefix.is_empty() { k.to_string() } else { format!("{prefix}.{k}") };
        match v {
            serde_yaml_ng::Value::Mapping(sub) => flatten(node, &name, sub, out)?,
            other => out.push((
                node.clone(),
                name.clone(),
                Value::from_yaml(other).ok_or(format!("parameter '{name}': unsupported value"))?,
            )),
        }
    }
    Ok(())
}

fn validate_base_name(n: &str) -> Result<(), ArgsError> {
    let ok = !n.is_empty()
        && !n.starts_with(|c: char| c.is_ascii_digit())
        && n.chars().all(|c| c.is_ascii_alphanumeric() || c == '_');
    if ok {
        Ok(())
    } else {
        Err(ArgsError::Name(
            n.into(),
            "a node name is letters, digits and '_', not starting with a digit".into(),
        ))
    }
}

fn validate_namespace(ns: &str) -> Result<(), ArgsError> {
    if !ns.starts_with('/') {
        return Err(ArgsError::Name(ns.into(), "a namespace must be absolute (start with '/')".into()));
    }
    if ns == "/" {
        return Ok(());
    }
    for part in ns.trim_end_matches('/').split('/').skip(1) {
        validate_base_name(part)
            .map_err(|_| ArgsError::Name(ns.into(), format!("bad namespace component '{part}'")))?;
    }
    Ok(())
}

/// The node's name, namespace and remappings: resolves topic names.
#[derive(Debug, Clone, PartialEq)]
pub struct Names {
    /// Node name.
    pub node: String,
    /// Namespace, absolute, without a trailing '/' (root: "/").
    pub namespace: String,
    /// Remappings that apply to this node, FROM and TO expanded.
    remaps: Vec<(String, String)>,
}

impl RosArgs {
    /// The names of a node called `default_node` in `default_ns` after
    /// `__node`, `__ns` and the remap rules that apply to it.
    pub fn names(&self, default_node: &str, default_ns: &str) -> Result<Names, ArgsError> {
        let node = self.node.clone().unwrap_or_else(|| default_node.to_string());
        validate_base_name(&node)?;
        let ns = self.namespace.clone().unwrap_or_else(|| default_ns.to_string());
        validate_namespace(&ns)?;
        let ns = if ns == "/" { ns } else { ns.trim_end_matches('/').to_string() };
        let mut names = Names { node: node.clone(), namespace: ns, remaps: vec![] };
        let mut remaps = vec![];
        for (n, from, to) in &self.remaps {
            if n.as_deref().is_none_or(|n| n == node) {
                remaps.push((names.expand(from)?, names.expand(to)?));
            }
        }
        names.remaps = remaps;
        Ok(names)
    }

    /// The parameters that apply to node `node`, last value winning, in
    /// first-seen order.
    pub fn params_for(&self, node: &str) -> Vec<(String, Value)> {
        let mut out: Vec<(String, Value)> = vec![];
        for (n, name, v) in &self.params {
            if n.as_deref().is_none_or(|n| n == node) {
                match out.iter_mut().find(|(k, _)| k == name) {
                    Some(slot) => slot.1 = v.clone(),
                    None => out.push((name.clone(), v.clone())),
                }
            }
        }
        out
    }
}

impl Names {
    /// The fully qualified name of `name` (relative: in the namespace; `~`:
    /// under the node), before remapping.
    pub fn expand(&self, name: &str) -> Result<String, ArgsError> {
        let base = if self.namespace == "/" { String::new() } else { self.namespace.clone() };
        let full = if let Some(rest) = name.strip_prefix('~') {
            format!("{base}/{}{rest}", self.node)
        } else if name.starts_with('/') {
            name.to_string()
        } else {
            format!("{base}/{name}")
        };
        let ok = full.len() > 1
            && !full.ends_with('/')
            && !full.contains("//")
            && full[1..].split('/').all(|p| validate_base_name(p).is_ok());
        if ok {
            Ok(full)
        } else {
            Err(ArgsError::Name(name.into(), format!("expands to '{full}', not a valid topic name")))
        }
    }

    /// The fully qualified name of `name` after the remap rules (the first
    /// rule whose FROM matches wins, as in rcl).
    pub fn resolve(&self, name: &str) -> Result<String, ArgsError> {
        let full = self.expand(name)?;
        Ok(self.remaps.iter().find(|(f, _)| *f == full).map_or(full, |(_, t)| t.clone()))
    }

    /// `full` split into (namespace, base name) for ros2-client's `Name::new`.
    pub fn split(full: &str) -> (String, String) {
        match full.rsplit_once('/') {
            Some(("", base)) => ("/".into(), base.into()),
            Some((ns, base)) => (ns.into(), base.into()),
            None => ("/".into(), full.into()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn s(v: &[&str]) -> Vec<String> {
        v.iter().map(|x| x.to_string()).collect()
    }

    #[test]
    fn remaps_namespaces_and_node_names_resolve_like_rcl() {
        let a = parse(&s(&[
            "--scene",
            "x.urdf",
            "--ros-args",
            "-r",
            "__node:=breaker",
            "-r",
            "__ns:=/lab/cell1",
            "-r",
            "impacts:=/robot/hits",
            "-r",
            "other_node:fragments:=nope",
            "--remap",
            "breaker:markers:=viz",
            "--",
            "--json",
        ]))
        .unwrap();
        assert_eq!(a.rest, ["--scene", "x.urdf", "--json"]);
        let n = a.names("shatter", "/").unwrap();
        assert_eq!((n.node.as_str(), n.namespace.as_str()), ("breaker", "/lab/cell1"));
        assert_eq!(n.resolve("impacts").unwrap(), "/robot/hits");
        assert_eq!(n.resolve("fragments").unwrap(), "/lab/cell1/fragments");
        assert_eq!(n.resolve("markers").unwrap(), "/lab/cell1/viz");
        assert_eq!(n.resolve("/tf").unwrap(), "/tf");
        assert_eq!(n.resolve("~/reset").unwrap(), "/lab/cell1/breaker/reset");
        assert_eq!(Names::split("/lab/cell1/fragments"), ("/lab/cell1".into(), "fragments".into()));
        assert_eq!(Names::split("/tf"), ("/".into(), "tf".into()));
        let root = parse(&[]).unwrap().names("shatter", "/").unwrap();
        assert_eq!(root.resolve("impacts").unwrap(), "/impacts");
        assert_eq!(root.resolve("~/reset").unwrap(), "/shatter/reset");
    }

    #[test]
    fn parameters_from_the_command_line_and_files_are_typed_and_last_wins() {
        let dir = tempfile::tempdir().unwrap();
        let f = dir.path().join("p.yaml");
        std::fs::write(
            &f,
            "/**:\n  ros__parameters:\n    window: 0.001\n    use_sim_time: true\nother:\n  ros__parameters:\n    window: 9.0\nshatter:\n  ros__parameters:\n    limits:\n      max_impulse: 50\n",
        )
        .unwrap();
        let a = parse(&s(&[
            "--ros-args",
            "--params-file",
            f.to_str().unwrap(),
            "-p",
            "window:=0.003",
            "-p",
            "fixed_frame:=map",
            "-p",
            "shatter:step:=0.01",
            "-p",
            "nobody:step:=1.0",
        ]))
        .unwrap();
        let p = a.params_for("shatter");
        let get = |k: &str| p.iter().find(|(n, _)| n == k).map(|(_, v)| v.clone());
        assert_eq!(get("window"), Some(Value::Double(0.003)));
        assert_eq!(get("use_sim_time"), Some(Value::Bool(true)));
        assert_eq!(get("limits.max_impulse"), Some(Value::Integer(50)));
        assert_eq!(get("fixed_frame"), Some(Value::String("map".into())));
        assert_eq!(get("step"), Some(Value::Double(0.01)));
    }

    #[test]
    fn bad_arguments_and_names_are_errors() {
        for bad in [
            &["--ros-args", "-r"][..],
            &["--ros-args", "-r", "nope"],
            &["--ros-args", "--frobnicate"],
            &["--ros-args", "-r", "__ns:=relative"],
            &["--ros-args", "-r", "__node:=9lives"],
        ] {
            assert!(parse(&s(bad)).is_err(), "{bad:?}");
        }
        let err = parse(&s(&["--ros-args", "--params-file", "/nonexistent.yaml"])).unwrap_err();
        assert!(err.to_string().contains("/nonexistent.yaml"), "{err}");
        let n = parse(&[]).unwrap().names("shatter", "/").unwrap();
        assert!(n.resolve("bad name").is_err());
        assert!(n.resolve("a//b").is_err());
    }
}
