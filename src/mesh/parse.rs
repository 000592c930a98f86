//! Mesh file bytes to [`TriMesh`]: STL (binary and ASCII) and COLLADA through
//! the `mesh-loader` crate; Wavefront OBJ through a reader of our own, because
//! the file's own vertex indexing must survive (mesh-loader de-indexes faces,
//! which would hide unreferenced and duplicate vertices from the report) and
//! coordinates must keep their full `f64` precision. The caller reads the
//! bytes; the only other files a format can name (OBJ material libraries) are
//! fetched through the `read` callback, so this module does no I/O of its own.

use std::{fmt, io, path::Path};

use super::{MeshError, Rgba, TriMesh};
use crate::geom::P3;

/// A mesh file format.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum MeshFormat {
    /// STL, binary or ASCII.
    Stl,
    /// Wavefront OBJ.
    Obj,
    /// COLLADA (.dae).
    Dae,
}

impl fmt::Display for MeshFormat {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            MeshFormat::Stl => "STL",
            MeshFormat::Obj => "OBJ",
            MeshFormat::Dae => "COLLADA",
        })
    }
}

impl MeshFormat {
    /// The format a file name's extension says, case-insensitively.
    pub fn from_path(path: &Path) -> Option<MeshFormat> {
        let ext = path.extension()?.to_str()?.to_ascii_lowercase();
        match ext.as_str() {
            "stl" => Some(MeshFormat::Stl),
            "obj" => Some(MeshFormat::Obj),
            "dae" => Some(MeshFormat::Dae),
            _ => None,
        }
    }
}

/// Checks a binary STL's triangle count against its length before any
/// parser sizes a buffer from it. ASCII STL (starting with `solid` and not of
/// the exact binary length) passes.
fn check_stl(name: &str, bytes: &[u8]) -> Result<(), MeshError> {
    let err = |message: String| MeshError::Parse { name: name.into(), format: MeshFormat::Stl, message };
    if bytes.len() < 84 {
        let ascii = bytes.trim_ascii_start().starts_with(b"solid");
        if ascii {
            return Ok(());
        }
        return Err(err(format!(
            "file is {} bytes, shorter than a binary STL header (84 bytes)",
            bytes.len()
        )));
    }
    let n = u32::from_le_bytes([bytes[80], bytes[81], bytes[82], bytes[83]]) as u64;
    let want = 84 + 50 * n;
    if want == bytes.len() as u64 {
        return Ok(());
    }
    if bytes.trim_ascii_start().starts_with(b"solid") {
        return Ok(()); // ASCII
    }
    if want > bytes.len() as u64 {
        return Err(err(format!(
            "truncated binary STL: header claims {n} triangles ({want} bytes), file has {} bytes",
            bytes.len()
        )));
    }
    Ok(()) // trailing bytes after the last triangle are tolerated
}

/// Parses mesh file `bytes` of `format`. `name` identifies the file in
/// errors and is the base for relative material-library names; `read` fetches
/// such auxiliary files. All sub-meshes of the file are merged into one mesh;
/// per-vertex colours, or else the first material's diffuse colour, become
/// per-triangle colours.
pub fn parse(
    name: &Path,
    bytes: &[u8],
    format: MeshFormat,
    read: impl FnMut(&Path) -> io::Result<Vec<u8>>,
) -> Result<TriMesh, MeshError> {
    // `read` is only used by OBJ (material libraries).
    let display = name.display().to_string();
    let err = |message: String| MeshError::Parse { name: display.clone(), format, message };
    if format == MeshFormat::Stl {
        check_stl(&display, bytes)?;
    }
    if format == MeshFormat::Obj {
        return parse_obj(&display, bytes, read);
    }
    let loader = mesh_loader::Loader::default().merge_meshes(false);
    let scene = match format {
        MeshFormat::Stl => loader.load_stl_from_slice(bytes, name),
        MeshFormat::Dae => loader.load_collada_from_slice(bytes, name),
        MeshFormat::Obj => unreachable!("OBJ is read by parse_obj"),
    }
    .map_err(|e| err(e.to_string()))?;

    let material_color: Option<Rgba> =
        scene.materials.iter().find_map(|m| m.color.diffuse).map(|c| [c[0], c[1], c[2], c[3]]);
    let mut out = TriMesh::default();
    let mut any_color = false;
    for m in &scene.meshes {
        let base = out.positions.len() as u32;
        let nv = m.vertices.len();
        for (ti, f) in m.faces.iter().enumerate() {
            for &i in f {
                if i as usize >= nv {
                    return Err(MeshError::BadIndex {
                        name: display.clone(),
                        triangle: out.triangles.len() + ti,
                        vertex: i,
                        count: nv,
                    });
                }
            }
        }
        out.positions.extend(m.vertices.iter().map(|v| P3::new(v[0] as f64, v[1] as f64, v[2] as f64)));
        let vcol = &m.colors[0];
        for f in &m.faces {
            out.triangles.push([f[0] + base, f[1] + base, f[2] + base]);
            if vcol.len() == nv {
                any_color = true;
                let mut c = [0.0f32; 4];
                for &i in f {
                    for k in 0..4 {
                        c[k] += vcol[i as usize][k] / 3.0;
                    }
                }
                out.colors.push(c);
            } else {
                out.colors.push(material_color.unwrap_or([0.8, 0.8, 0.8, 1.0]));
            }
        }
    }
    if !any_color && material_color.is_none() {
        out.colors.clear();
    }
    Ok(out)
}

/// Wavefront OBJ geometry: `v` (with optional RGB vertex colours), `f`
/// (polygons fan-triangulated; `v`, `v/vt`, `v//vn`, `v/vt/vn`; negative
/// indices relative to the end), `usemtl` with `Kd` colours from `mtllib`
/// files fetched through `read`. Other statements are ignored.
fn parse_obj(
    name: &str,
    bytes: &[u8],
    mut read: impl FnMut(&Path) -> io::Result<Vec<u8>>,
) -> Result<TriMesh, MeshError> {
    let err = |line: usize, message: String| MeshError::Parse {
        name: name.into(),
        format: MeshFormat::Obj,
        message: format!("line {line}: {message}"),
    };
    let text = String::from_utf8_lossy(bytes);
    let mut m = TriMesh::default();
    let mut vcolors: Vec<Option<Rgba>> = Vec::new();
    let mut any_vcolor = false;
    let mut kd: std::collections::HashMap<String, Rgba> = Default::default();
    let mut current: Option<Rgba> = None;
    let mut tri_colors: Vec<Option<Rgba>> = Vec::new();
    let mut poly: Vec<u32> = Vec::new();
    for (ln, raw_line) in text.lines().enumerate() {
        let line_no = ln + 1;
        let line = raw_line.split('#').next().unwrap_or("").trim();
        let mut it = line.split_whitespace();
        match it.next() {
            Some("v") => {
                let vals: Result<Vec<f64>, _> = it.map(str::parse::<f64>).collect();
                let vals = vals.map_err(|e| err(line_no, format!("bad vertex: {e}")))?;
                if vals.len() < 3 {
                    return Err(err(line_no, format!("vertex has {} coordinates, needs 3", vals.len())));
                }
                m.positions.push(P3::new(vals[0], vals[1], vals[2]));
                if vals.len() >= 6 {
                    any_vcolor = true;
                    vcolors.push(Some([vals[3] as f32, vals[4] as f32, vals[5] as f32, 1.0]));
                } else {
                    vcolors.push(None);
                }
            }
            Some("f") => {
                poly.clear();
                let n = m.positions.len() as i64;
                for tok in it {
                    let idx = tok.split('/').next().unwrap_or("");
                    let i: i64 = idx.parse().map_err(|_| err(line_no, format!("bad face index '{tok}'")))?;
                    let abs = if i < 0 { n + i } else { i - 1 };
                    if abs < 0 || abs >= n {
                        return Err(err(
                            line_no,
                            format!("face index {i} is out of range ({n} vertices so far)"),
                        ));
                    }
                    poly.push(abs as u32);
                }
                if poly.len() < 3 {
                    return Err(err(line_no, format!("face has {} vertices, needs 3", poly.len())));
                }
                for k in 1..poly.len() - 1 {
                    m.triangles.push([poly[0], poly[k], poly[k + 1]]);
                    tri_colors.push(current);
                }
            }
            Some("mtllib") => {
                for lib in it {
                    if let Ok(b) = read(Path::new(lib)) {
                        parse_mtl(&String::from_utf8_lossy(&b), &mut kd);
                    }
                }
            }
            Some("usemtl") => current = it.next().and_then(|n| kd.get(n).copied()),
            _ => {}
        }
    }
    if any_vcolor {
        m.colors = m
            .triangles
            .iter()
            .map(|t| {
                let mut c = [0.0f32; 4];
                for &i in t {
                    let vc = vcolors[i as usize].unwrap_or([0.8, 0.8, 0.8, 1.0]);
                    for k in 0..4 {
                        c[k] += vc[k] / 3.0;
                    }
                }
                c
            })
            .collect();
    } else if tri_colors.iter().any(Option::is_some) {
        m.colors = tri_colors.iter().map(|c| c.unwrap_or([0.8, 0.8, 0.8, 1.0])).collect();
    }
    Ok(m)
}

fn parse_mtl(text: &str, kd: &mut std::collections::HashMap<String, Rgba>) {
    let mut name: Option<String> = None;
    for line in text.lines() {
        let mut it = line.split_whitespace();
        match it.next() {
            Some("newmtl") => name = it.next().map(str::to_string),
            Some("Kd") => {
                let v: Vec<f32> = it.filter_map(|t| t.parse().ok()).collect();
                if let (Some(n), [r, g, b, ..]) = (&name, v.as_slice()) {
                    kd.insert(n.clone(), [*r, *g, *b, 1.0]);
                }
            }
            _ => {}
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn no_read(_: &Path) -> io::Result<Vec<u8>> {
        Err(io::Error::new(io::ErrorKind::NotFound, "no aux files"))
    }

    #[test]
    fn huge_claimed_stl_is_refused_without_allocating() {
        let mut b = vec![0u8; 84 + 50];
        b[80..84].copy_from_slice(&40_000_000u32.to_le_bytes());
        let e = parse(Path::new("big.stl"), &b, MeshFormat::Stl, no_read).unwrap_err();
        assert!(e.to_string().contains("claims 40000000 triangles"), "{e}");
    }

    #[test]
    fn ascii_stl_parses() {
        let s = b"solid t\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\nvertex 0 1 0\nendloop\nendfacet\nendsolid t\n";
        let m = parse(Path::new("t.stl"), s, MeshFormat::Stl, no_read).unwrap();
        assert_eq!(m.triangle_count(), 1);
        assert_eq!(m.positions[1], P3::new(1.0, 0.0, 0.0));
    }

    #[test]
    fn obj_parses() {
        let s = b"v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nv 5 5 5\nf 1 3 2\nf 1/1 2/2 4/4\nf 2//1 3//1 4//1\nf -3 -5 -2\n";
        let m = parse(Path::new("t.obj"), s, MeshFormat::Obj, no_read).unwrap();
        assert_eq!((m.vertex_count(), m.triangle_count()), (5, 4));
        assert_eq!(m.triangles[3], [2, 0, 3]);
        let quad = b"v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1 2 3 4\n";
        assert_eq!(parse(Path::new("q.obj"), quad, MeshFormat::Obj, no_read).unwrap().triangle_count(), 2);
        let bad = b"v 0 0 0\nf 1 2 3\n";
        let e = parse(Path::new("b.obj"), bad, MeshFormat::Obj, no_read).unwrap_err();
        assert!(e.to_string().contains("line 2"), "{e}");
    }
}
