//! The session's geometry on `markers`, and the policy that keeps the whole
//! scene in the topic's transient-local history.
//!
//! `markers` is reliable and transient local with a keep-last history of
//! [`SessionParams::marker_history`](super::SessionParams::marker_history)
//! messages: a subscriber that joins late gets at most that many of the
//! last messages (and at most its own history depth). Messages carry
//! changes (an object's DELETEs, then its fragments' ADDs), so the scene is
//! the sum of the messages since the last *snapshot*: a DELETEALL followed
//! by every static link, intact object, fragment and projectile.
//! [`MarkerLog`] counts the messages since the last snapshot; a change that
//! would push that snapshot out of the history goes out as a new snapshot
//! instead, so the last `marker_history` messages always draw the current
//! scene, whatever happened before. A snapshot is also sent on request
//! ([`super::Session::resync_markers`]: the transport lost a message).
//!
//! Intact objects and static links are drawn from their URDF visuals:
//! primitives as CUBE, CYLINDER and SPHERE markers (a few hundred bytes),
//! meshes as the file's triangles (not the subdivided simulation mesh).
//! Fragments are TRIANGLE_LISTs of their surfaces in their own frames.
//! Every marker is frame-locked, so /tf alone moves it.

use nalgebra::{Isometry3, Translation3};

use crate::{
    mesh::TriMesh,
    msgs::{self, ColorRGBA, Header, Marker, MarkerArray, Time},
    scene::{Geometry, Link},
};

/// Largest serialized size of one MarkerArray message, bytes. A sample that
/// large arrives only after seconds of fragment repair at a Fast DDS reader
/// on Linux defaults (its socket receive buffer, about 208 KiB, holds three
/// 64 KiB datagrams); 128 kB samples arrive at once. Measured in
/// tests/it/ros.rs.
pub const MAX_MARKER_BYTES: usize = 128_000;

/// Colour of static links without a URDF colour.
const STATIC_GREY: ColorRGBA = ColorRGBA { r: 0.6, g: 0.6, b: 0.62, a: 1.0 };

/// Counts the marker messages since the last snapshot.
#[derive(Debug, Clone, Default)]
pub(super) struct MarkerLog {
    /// Messages since the last snapshot began, that snapshot's included.
    since_snapshot: usize,
    /// The next marker output is a snapshot.
    due: bool,
}

/// What [`MarkerLog::plan`] decided.
pub(super) enum Plan {
    /// Send these change messages.
    Changes(Vec<MarkerArray>),
    /// Send a snapshot instead.
    Snapshot,
}

impl MarkerLog {
    /// A log whose first output is a snapshot.
    pub(super) fn new() -> MarkerLog {
        MarkerLog { since_snapshot: 0, due: true }
    }

    /// Asks for a snapshot at the next output.
    pub(super) fn request(&mut self) {
        self.due = true;
    }

    /// Whether the next output must be a snapshot.
    pub(super) fn due(&self) -> bool {
        self.due
    }

    /// Sends `changes` as they are if the last snapshot stays within
    /// `history` messages, else a snapshot.
    pub(super) fn plan(&mut self, changes: Vec<MarkerArray>, history: usize) -> Plan {
        if !self.due && self.since_snapshot + changes.len() <= history {
            self.since_snapshot += changes.len();
            Plan::Changes(changes)
        } else {
            Plan::Snapshot
        }
    }

    /// A snapshot of `messages` messages went out.
    pub(super) fn snapshot_sent(&mut self, messages: usize) {
        self.since_snapshot = messages;
        self.due = false;
    }
}

/// The marker that clears every namespace (a snapshot's first).
pub(super) fn delete_all(frame: &str, stamp: Time) -> Marker {
    Marker { header: header(frame, stamp), action: Marker::DELETEALL, ..Default::default() }
}

/// Markers drawing `link`'s visuals in the link's frame (namespace and
/// frame: `ns`), with ids from 0 and the given stamp; `color` replaces the
/// visuals' own colours when given. Primitives become primitive markers;
/// mesh visuals their triangles of [`Link::mesh`].
pub(super) fn visual_markers(ns: &str, link: &Link, color: Option<ColorRGBA>, stamp: Time) -> Vec<Marker> {
    let mut out = vec![];
    let mut next = 0;
    for v in &link.visuals {
        let c = color.unwrap_or_else(|| {
            let own = v.color.or_else(|| link.mesh.colors.get(v.triangles.start).copied());
            own.map_or(STATIC_GREY, |c| ColorRGBA { r: c[0], g: c[1], b: c[2], a: c[3] })
        });
        let mut prim = |type_: i32, at: Isometry3<f64>, scale: [f64; 3]| {
            out.push(Marker {
                header: header(ns, stamp),
                ns: ns.to_string(),
                id: next,
                type_,
                action: Marker::ADD,
                pose: (&at).into(),
                scale: msgs::Vector3 { x: scale[0], y: scale[1], z: scale[2] },
                color: c,
                frame_locked: true,
                ..Default::default()
            });
            next += 1;
        };
        match v.geometry {
            Geometry::Box { size } => prim(Marker::CUBE, v.origin, size),
            Geometry::Cylinder { radius, length } => {
                prim(Marker::CYLINDER, v.origin, [2.0 * radius, 2.0 * radius, length])
            }
            Geometry::Sphere { radius } => prim(Marker::SPHERE, v.origin, [2.0 * radius; 3]),
            Geometry::Capsule { radius, length } => {
                prim(Marker::CYLINDER, v.origin, [2.0 * radius, 2.0 * radius, length]);
                for z in [-0.5 * length, 0.5 * length] {
                    prim(Marker::SPHERE, v.origin * Translation3::new(0.0, 0.0, z), [2.0 * radius; 3]);
                }
            }
            Geometry::Mesh { .. } => {
                let part = TriMesh {
                    positions: link.mesh.positions.clone(),
                    triangles: link.mesh.triangles[v.triangles.clone()].to_vec(),
                    colors: vec![],
                };
                out.extend(triangle_markers(ns, ns, &part, c, stamp, &mut next));
            }
        }
    }
    out
}

/// Triangle-list markers of `mesh` (in `frame`), split so that none is above
/// about [`MAX_MARKER_BYTES`]; ids from `next`.
pub(super) fn triangle_markers(
    ns: &str,
    frame: &str,
    mesh: &TriMesh,
    c: ColorRGBA,
    stamp: Time,
    next: &mut i32,
) -> Vec<Marker> {
    // 72 bytes a triangle; chunks of even size, so that small markers fit
    // beside them in a message.
    let per = ((MAX_MARKER_BYTES - 1000) / 72).max(1);
    let n = mesh.triangles.len().div_ceil(per).max(1);
    let per = mesh.triangles.len().div_ceil(n).max(1);
    let mut out = vec![];
    for chunk in mesh.triangles.chunks(per) {
        let points =
            chunk.iter().flat_map(|t| t.map(|i| msgs::Point::from(mesh.positions[i as usize]))).collect();
        out.push(Marker {
            header: header(frame, stamp),
            ns: ns.to_string(),
            id: *next,
            type_: Marker::TRIANGLE_LIST,
            action: Marker::ADD,
            pose: identity(),
            scale: msgs::Vector3 { x: 1.0, y: 1.0, z: 1.0 },
            color: c,
            frame_locked: true,
            points,
            ..Default::default()
        });
        *next += 1;
    }
    out
}

/// The identity pose.
pub(super) fn identity() -> msgs::Pose {
    msgs::Pose { orientation: msgs::Quaternion { w: 1.0, ..Default::default() }, ..Default::default() }
}

/// A header in `frame` at `stamp`.
pub(super) fn header(frame: &str, stamp: Time) -> Header {
    Header { stamp, frame_id: frame.to_string() }
}

/// Serialized size estimate of a marker, bytes.
pub(super) fn marker_bytes(m: &Marker) -> usize {
    400 + m.ns.len() + m.header.frame_id.len() + 24 * m.points.len() + 16 * m.colors.len()
}

/// Serialized size estimate of a marker array, bytes.
pub fn marker_array_bytes(a: &MarkerArray) -> usize {
    4 + a.markers.iter().map(marker_bytes).sum::<usize>()
}

/// Packs markers into MarkerArray messages of at most [`MAX_MARKER_BYTES`]
/// each: each marker into the first message with room (the first marker
/// stays first: a snapshot's DELETEALL), a marker above the bound alone.
pub fn pack_markers(markers: Vec<Marker>) -> Vec<MarkerArray> {
    let mut out: Vec<(usize, MarkerArray)> = vec![];
    for m in markers {
        let b = marker_bytes(&m);
        match out.iter_mut().find(|(size, _)| size + b <= MAX_MARKER_BYTES) {
            Some((size, a)) => {
                *size += b;
                a.markers.push(m);
            }
            None => out.push((4 + b, MarkerArray { markers: vec![m] })),
        }
    }
    out.into_iter().map(|(_, a)| a).collect()
}

/// Whether `m` is (the first message of) a snapshot.
pub fn is_snapshot(m: &MarkerArray) -> bool {
    m.markers.first().is_some_and(|k| k.action == Marker::DELETEALL)
}
