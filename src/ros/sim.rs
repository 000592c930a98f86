//! The node's simulation side: scene objects, impacts applied at step
//! boundaries, and the messages they produce. Knows the message types of
//! [`super::msgs`] but not ros2-client: the transport lives in
//! [`super`] (`mod.rs`).

use std::{
    collections::VecDeque,
    path::Path,
    sync::atomic::{AtomicU64, Ordering},
    time::{Duration, Instant},
};

use nalgebra::{Isometry3, Translation3};

use crate::msgs::{self, ColorRGBA, Header, Marker, MarkerArray, Time};
use crate::{
    config::{Config, Material},
    fragments::Fragment,
    geom::P3,
    mesh::TriMesh,
    pipeline::{AdvanceReport, Breakable, Setup},
    shell::ShellParams,
    springs::{Impulse, Loads},
    Error,
};

/// The world frame every pose is expressed in.
pub const WORLD: &str = "world";

/// Largest serialized size of one MarkerArray message, bytes. The issue's
/// limit is 1 MB, but a sample that large arrives only after seconds of
/// fragment repair at a Fast DDS reader on Linux defaults (its socket receive
/// buffer, about 208 KiB, holds three 64 KiB datagrams); 128 kB samples
/// arrive at once. Measured in tests/it/ros.rs.
pub const MAX_MARKER_BYTES: usize = 128_000;

/// Tunables of the node's simulation loop (SI units).
#[derive(Debug, Clone, PartialEq)]
pub struct SimParams {
    /// Period of the fixed-step loop, s (impacts are applied at its boundaries).
    pub step: f64,
    /// Simulated time of the spring/fracture stages per impact, s.
    pub window: f64,
    /// Impacts with a larger impulse magnitude are rejected, N*s.
    pub max_impulse: f64,
    /// Impacts spread over a longer time are rejected, s.
    pub max_duration: f64,
    /// Contact radius used when an impact says 0, m.
    pub default_radius: f64,
    /// Impacts with a larger radius are rejected, m.
    pub max_radius: f64,
    /// Period of /tf and `fragments` publication, s.
    pub publish_period: f64,
    /// Shortest interval between two warnings about rejected impacts, s.
    pub warn_interval: f64,
}

impl Default for SimParams {
    fn default() -> Self {
        SimParams {
            step: 0.02,
            window: 0.002,
            max_impulse: 100.0,
            max_duration: 0.01,
            default_radius: 0.005,
            max_radius: 0.1,
            publish_period: 0.1,
            warn_interval: 1.0,
        }
    }
}

/// One breakable object of the scene, ready to be built.
#[derive(Debug, Clone)]
pub struct SceneObject {
    /// Link name (the marker namespace and the frame of the intact object).
    pub name: String,
    /// Pose of the link frame in the world frame.
    pub link_pose: Isometry3<f64>,
    /// Clean surface mesh in the world frame, m.
    pub mesh: TriMesh,
    /// Material.
    pub material: Material,
    /// Shell thickness, m.
    pub thickness: f64,
}

impl SceneObject {
    /// The pipeline setup the node uses for this object.
    pub fn setup(&self) -> Setup {
        Setup { shell: ShellParams { thickness: self.thickness, ..Default::default() }, ..Default::default() }
    }

    /// Builds the object's shell, springs and fracture state (0.1-2 s for
    /// the bundled objects).
    pub fn build(&self) -> Result<Breakable, Error> {
        Breakable::new(&self.mesh, &self.material, &self.setup())
    }
}

/// The breakable objects of the scene file `scene` (URDF or mesh), in file order.
pub fn load_objects(scene: &Path, config: &Config) -> Result<Vec<SceneObject>, Error> {
    let sc = crate::scene::load(scene, config)?;
    let mut out = vec![];
    for link in sc.breakables().filter(|l| !l.mesh.triangles.is_empty()) {
        let (name, mesh, material, thickness) =
            crate::app::fracture::load_object(scene, Some(&link.name), config)?;
        let material = config.materials.get(&material, &format!("link '{name}'"))?.clone();
        out.push(SceneObject { name, link_pose: link.world_pose, mesh, material, thickness });
    }
    if out.is_empty() {
        return Err(Error::Scene(crate::scene::SceneError::Urdf {
            path: scene.to_path_buf(),
            line: None,
            message: "no breakable link with geometry".into(),
        }));
    }
    Ok(out)
}

/// Why an impact was rejected.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Rejected {
    /// A field is NaN or infinite.
    #[error("non-finite field '{0}'")]
    NonFinite(&'static str),
    /// The impulse magnitude is above the bound, N*s.
    #[error("impulse {got:.3e} N*s above the bound {max:.3e} N*s")]
    Impulse {
        /// Magnitude, N*s.
        got: f64,
        /// Bound, N*s.
        max: f64,
    },
    /// Duration negative or above the bound, s.
    #[error("duration {0} s outside [0, bound]")]
    Duration(f64),
    /// Radius negative or above the bound, m.
    #[error("radius {0} m outside [0, bound]")]
    Radius(f64),
    /// The frame is neither empty nor the world frame.
    #[error("frame '{0}' is not '{WORLD}' (no tf lookup yet)")]
    Frame(String),
    /// No object of that name (or it could not be built).
    #[error("no breakable object '{0}' (or it could not be built)")]
    UnknownObject(String),
}

/// An impact that passed validation, in the world frame.
#[derive(Debug, Clone, PartialEq)]
pub struct ValidImpact {
    /// Object index.
    pub object: usize,
    /// Contact point, m.
    pub point: P3,
    /// Impulse, N*s.
    pub impulse: [f64; 3],
    /// Duration, s.
    pub duration: f64,
    /// Radius, m.
    pub radius: f64,
}

/// Checks an Impact message against the bounds of `p` and the objects.
pub fn validate(m: &msgs::Impact, p: &SimParams, objects: &[&SceneObject]) -> Result<ValidImpact, Rejected> {
    let fields = [
        ("point.x", m.point.x),
        ("point.y", m.point.y),
        ("point.z", m.point.z),
        ("impulse.x", m.impulse.x),
        ("impulse.y", m.impulse.y),
        ("impulse.z", m.impulse.z),
        ("duration", m.duration),
        ("radius", m.radius),
    ];
    if let Some((name, _)) = fields.iter().find(|(_, v)| !v.is_finite()) {
        return Err(Rejected::NonFinite(name));
    }
    let j = [m.impulse.x, m.impulse.y, m.impulse.z];
    let mag = (j[0] * j[0] + j[1] * j[1] + j[2] * j[2]).sqrt();
    if mag > p.max_impulse {
        return Err(Rejected::Impulse { got: mag, max: p.max_impulse });
    }
    if !(0.0..=p.max_duration).contains(&m.duration) {
        return Err(Rejected::Duration(m.duration));
    }
    if !(0.0..=p.max_radius).contains(&m.radius) {
        return Err(Rejected::Radius(m.radius));
    }
    let frame = m.header.frame_id.trim_start_matches('/');
    if !(frame.is_empty() || frame == WORLD) {
        return Err(Rejected::Frame(m.header.frame_id.clone()));
    }
    let point = P3::new(m.point.x, m.point.y, m.point.z);
    let object = if m.object.is_empty() {
        nearest_object(objects, &point).ok_or_else(|| Rejected::UnknownObject(String::new()))?
    } else {
        objects
            .iter()
            .position(|o| o.name == m.object)
            .ok_or_else(|| Rejected::UnknownObject(m.object.clone()))?
    };
    let radius = if m.radius > 0.0 { m.radius } else { p.default_radius };
    Ok(ValidImpact { object, point, impulse: j, duration: m.duration, radius })
}

/// The object with a surface vertex nearest to `p`.
fn nearest_object(objects: &[&SceneObject], p: &P3) -> Option<usize> {
    let d = |o: &SceneObject| o.mesh.positions.iter().map(|q| (q - p).norm()).fold(f64::INFINITY, f64::min);
    (0..objects.len()).min_by(|&a, &b| d(objects[a]).total_cmp(&d(objects[b])))
}

/// A message for the publishing task.
#[derive(Debug, Clone)]
pub enum Outgoing {
    /// On `fragments`.
    Fragments(msgs::FragmentArray),
    /// On `/tf`.
    Tf(msgs::TFMessage),
    /// On `markers`.
    Markers(msgs::MarkerArray),
    /// On `fracture_events`.
    Event(msgs::FractureEvent),
}

/// Counters of the node, readable from any thread.
#[derive(Debug, Default)]
pub struct Counters {
    /// Impact messages received.
    pub impacts_received: AtomicU64,
    /// Impacts rejected by validation.
    pub impacts_rejected: AtomicU64,
    /// Impacts applied to an object.
    pub impacts_applied: AtomicU64,
    /// Fracture events (windows with at least one split).
    pub fractures: AtomicU64,
    /// Outgoing messages dropped because the publishing queue was full.
    pub dropped: AtomicU64,
    /// Messages published.
    pub published: AtomicU64,
    /// Publications that failed (e.g. a slow reliable reader).
    pub publish_errors: AtomicU64,
    /// Marker messages over [`MAX_MARKER_BYTES`] that could not be split (not sent).
    pub oversized: AtomicU64,
}

impl Counters {
    /// Adds one to `c`.
    pub fn inc(c: &AtomicU64) {
        c.fetch_add(1, Ordering::Relaxed);
    }
}

/// A fragment as the node keeps it: a rigid body with a frame.
///
/// Seam for the rigid-body stage (issue 6): `pose` and `twist` are where
/// integration of the fragments' motion will write; for now fragments stay
/// static at the pose the fracture stage gave them (twist zero).
#[derive(Debug, Clone)]
pub struct Body {
    /// Fragment id within its object.
    pub id: u32,
    /// TF frame, "OBJECT/fragment_ID".
    pub frame: String,
    /// Pose of the body frame (origin at the centre of mass) in the world frame.
    pub pose: Isometry3<f64>,
    /// Velocity (static for now: zero), m/s and rad/s.
    pub twist: msgs::Twist,
    /// Mass, kg.
    pub mass: f64,
    /// Half extents of the bounding box in the body frame, m.
    pub half_extents: [f64; 3],
    /// Closed surface in the body frame, m.
    pub surface: TriMesh,
    /// When it was created (node time).
    pub created: Time,
}

impl Body {
    /// The body of fragment `f` of object `object`, created at `now`.
    pub fn of_fragment(object: &str, f: &Fragment, now: Time) -> Body {
        let pose = Isometry3::from_parts(Translation3::from(f.motion.com.coords), f.pose.rotation);
        let mut surface = f.surface.clone();
        for p in &mut surface.positions {
            *p = pose.inverse_transform_point(p);
        }
        let bb = surface.aabb();
        let half = [0, 1, 2].map(|k| 0.5 * (bb.max[k] - bb.min[k]).max(0.0));
        Body {
            id: f.id,
            frame: format!("{object}/fragment_{}", f.id),
            pose,
            twist: msgs::Twist::default(),
            mass: f.mass,
            half_extents: half,
            surface,
            created: now,
        }
    }
}

/// State of one object in the node.
#[derive(Debug)]
pub struct ObjectState {
    /// The scene object.
    pub object: SceneObject,
    /// Its simulation, once built.
    pub breakable: Option<Breakable>,
    /// Building it failed (its impacts are rejected).
    pub failed: bool,
    /// Its fragments once hit (empty: intact, never hit).
    pub bodies: Vec<Body>,
    /// Marker ids published in its namespace (deleted on the next change).
    pub marker_ids: Vec<i32>,
    /// Next marker id.
    pub next_marker: i32,
}

/// The node's simulation: the objects and the impacts waiting for them.
#[derive(Debug)]
pub struct Sim {
    /// Tunables.
    pub params: SimParams,
    /// The objects.
    pub objects: Vec<ObjectState>,
    /// Impacts waiting for their object to be built.
    pub pending: VecDeque<ValidImpact>,
    last_warn: Option<Instant>,
    suppressed: u64,
}

/// Node time now (wall clock since the Unix epoch).
pub fn now() -> Time {
    let t = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).unwrap_or(Duration::ZERO);
    Time { sec: t.as_secs().min(i32::MAX as u64) as i32, nanosec: t.subsec_nanos() }
}

fn color(m: &Material) -> ColorRGBA {
    let [r, g, b, a] = m.color;
    ColorRGBA { r, g, b, a }
}

fn header(frame: &str, stamp: Time) -> Header {
    Header { stamp, frame_id: frame.to_string() }
}

/// Serialized size estimate of a triangle-list marker, bytes.
fn marker_bytes(m: &Marker) -> usize {
    400 + m.ns.len() + m.header.frame_id.len() + 24 * m.points.len() + 16 * m.colors.len()
}

/// Triangle-list markers of `mesh` (in `frame`), split so that none is above
/// about [`MAX_MARKER_BYTES`]; ids from `next`.
fn triangle_markers(
    ns: &str,
    frame: &str,
    mesh: &TriMesh,
    c: ColorRGBA,
    stamp: Time,
    next: &mut i32,
) -> Vec<Marker> {
    let per = ((MAX_MARKER_BYTES - 1000) / 72).max(1); // 72 bytes a triangle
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
            pose: msgs::Pose::default(),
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

/// Packs markers into MarkerArray messages of at most [`MAX_MARKER_BYTES`] each.
pub fn pack_markers(markers: Vec<Marker>) -> Vec<MarkerArray> {
    let mut out: Vec<MarkerArray> = vec![];
    let mut size = 0;
    for m in markers {
        let b = marker_bytes(&m);
        if out.is_empty() || size + b > MAX_MARKER_BYTES {
            out.push(MarkerArray::default());
            size = 0;
        }
        size += b;
        if let Some(last) = out.last_mut() {
            last.markers.push(m);
        }
    }
    out
}

impl Sim {
    /// A simulation of `objects` (not yet built).
    pub fn new(objects: Vec<SceneObject>, params: SimParams) -> Sim {
        let objects = objects
            .into_iter()
            .map(|object| ObjectState {
                object,
                breakable: None,
                failed: false,
                bodies: vec![],
                marker_ids: vec![],
                next_marker: 0,
            })
            .collect();
        Sim { params, objects, pending: VecDeque::new(), last_warn: None, suppressed: 0 }
    }

    /// Warns about a rejected impact, at most once per `warn_interval`.
    pub fn warn_rejected(&mut self, why: &Rejected) {
        let t = Instant::now();
        match self.last_warn {
            Some(l) if t.duration_since(l).as_secs_f64() < self.params.warn_interval => self.suppressed += 1,
            _ => {
                tracing::warn!(
                    "impact rejected: {why} ({} more rejected since the last warning)",
                    self.suppressed
                );
                self.last_warn = Some(t);
                self.suppressed = 0;
            }
        }
    }

    /// Markers replacing everything previously published for object `i`.
    fn object_markers(&mut self, i: usize, stamp: Time) -> Vec<Marker> {
        let o = &mut self.objects[i];
        let mut out: Vec<Marker> = o
            .marker_ids
            .drain(..)
            .map(|id| Marker {
                header: header(WORLD, stamp),
                ns: o.object.name.clone(),
                id,
                action: Marker::DELETE,
                ..Default::default()
            })
            .collect();
        let c = color(&o.object.material);
        let mut next = o.next_marker;
        if o.bodies.is_empty() {
            let mut local = o.object.mesh.clone();
            for p in &mut local.positions {
                *p = o.object.link_pose.inverse_transform_point(p);
            }
            out.extend(triangle_markers(&o.object.name, &o.object.name, &local, c, stamp, &mut next));
        } else {
            for b in &o.bodies {
                out.extend(triangle_markers(&o.object.name, &b.frame, &b.surface, c, stamp, &mut next));
            }
        }
        o.next_marker = next;
        o.marker_ids.extend(out.iter().filter(|m| m.action == Marker::ADD).map(|m| m.id));
        out
    }

    /// The markers of every object (startup), packed into messages.
    pub fn all_markers(&mut self, stamp: Time) -> Vec<MarkerArray> {
        let mut all = vec![];
        for i in 0..self.objects.len() {
            all.extend(self.object_markers(i, stamp));
        }
        pack_markers(all)
    }

    /// /tf: the frame of every intact object and every fragment, children of `world`.
    pub fn tf(&self, stamp: Time) -> msgs::TFMessage {
        let mut transforms = vec![];
        for o in &self.objects {
            if o.bodies.is_empty() {
                transforms.push(msgs::TransformStamped {
                    header: header(WORLD, stamp),
                    child_frame_id: o.object.name.clone(),
                    transform: (&o.object.link_pose).into(),
                });
            }
            for b in &o.bodies {
                transforms.push(msgs::TransformStamped {
                    header: header(WORLD, stamp),
                    child_frame_id: b.frame.clone(),
                    transform: (&b.pose).into(),
                });
            }
        }
        msgs::TFMessage { transforms }
    }

    /// All fragments (of objects hit at least once), in the world frame.
    pub fn fragments(&self, stamp: Time) -> msgs::FragmentArray {
        let mut fragments = vec![];
        for o in &self.objects {
            for b in &o.bodies {
                fragments.push(msgs::Fragment {
                    object: o.object.name.clone(),
                    id: b.id,
                    frame_id: b.frame.clone(),
                    pose: (&b.pose).into(),
                    twist: b.twist,
                    mass: b.mass,
                    half_extents: msgs::Vector3 {
                        x: b.half_extents[0],
                        y: b.half_extents[1],
                        z: b.half_extents[2],
                    },
                    triangle_count: b.surface.triangles.len() as u32,
                    created: b.created,
                });
            }
        }
        msgs::FragmentArray { header: header(WORLD, stamp), fragments }
    }

    /// Applies a validated impact to its (built) object: runs the spring and
    /// fracture stages for the window and returns the messages to publish.
    pub fn apply(&mut self, imp: &ValidImpact, counters: &Counters) -> Result<Vec<Outgoing>, Error> {
        let window = self.params.window.max(imp.duration);
        let o = &mut self.objects[imp.object];
        let Some(b) = o.breakable.as_mut() else {
            return Err(Error::Internal(format!("object '{}' applied before it was built", o.object.name)));
        };
        let done = advance(b, imp, window)?;
        Ok(self.finish(imp.object, done, counters))
    }

    /// The messages after object `i` advanced (`done`): its new fragments
    /// replace its bodies; markers, /tf, fragments and a fracture event if
    /// it cracked.
    pub fn finish(&mut self, i: usize, done: Advanced, counters: &Counters) -> Vec<Outgoing> {
        let Advanced { report: rep, fragments: frags, applied, window, wall_s } = done;
        let o = &mut self.objects[i];
        let before = if o.bodies.is_empty() { 1 } else { o.bodies.len() };
        let stamp = now();
        tracing::info!(
            "impact on '{}': {} splits, {} fragments, {:.3} ms simulated in {:.3} s",
            o.object.name,
            rep.splits,
            frags.len(),
            window * 1e3,
            wall_s
        );
        let name = o.object.name.clone();
        let old: Vec<Time> = o.bodies.iter().map(|b| b.created).collect();
        o.bodies = frags
            .iter()
            .map(|f| {
                let created = if frags.len() == old.len() { old[f.id as usize] } else { stamp };
                Body::of_fragment(&name, f, created)
            })
            .collect();
        Counters::inc(&counters.impacts_applied);
        let mut out = vec![];
        for m in pack_markers(self.object_markers(i, stamp)) {
            out.push(Outgoing::Markers(m));
        }
        out.push(Outgoing::Tf(self.tf(stamp)));
        out.push(Outgoing::Fragments(self.fragments(stamp)));
        if rep.splits > 0 {
            Counters::inc(&counters.fractures);
            let n = self.objects[i].bodies.len();
            out.push(Outgoing::Event(msgs::FractureEvent {
                header: header(WORLD, stamp),
                object: name,
                splits: rep.splits.min(u32::MAX as usize) as u32,
                new_fragment_ids: (before.min(n) as u32..n as u32).collect(),
                location: applied.into(),
                energy: 0.0,
            }));
        }
        out
    }
}

/// What [`advance`] did to one object.
#[derive(Debug, Clone)]
pub struct Advanced {
    /// Substeps, splits, strain.
    pub report: AdvanceReport,
    /// The object's fragments after it.
    pub fragments: Vec<Fragment>,
    /// The surface point the impulse was applied at, m (world frame).
    pub applied: P3,
    /// Simulated time, s.
    pub window: f64,
    /// Wall time it took, s.
    pub wall_s: f64,
}

/// Runs the spring and fracture stages of `b` for `window` simulated
/// seconds under impact `imp` (at the surface point nearest to its point).
/// Needs nothing but the object, so it can run on a worker thread.
pub fn advance(b: &mut Breakable, imp: &ValidImpact, window: f64) -> Result<Advanced, Error> {
    let applied = b.nearest_surface_point(imp.point);
    let loads = Loads {
        impulses: vec![Impulse {
            point: applied.into(),
            impulse: imp.impulse,
            radius: imp.radius,
            start: b.sim.state.time,
            duration: imp.duration,
        }],
        ..Default::default()
    };
    let t0 = Instant::now();
    let report = b.advance(window, &loads)?;
    let fragments = b.fragments();
    Ok(Advanced { report, fragments, applied, window, wall_s: t0.elapsed().as_secs_f64() })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{config::Materials, mesh::primitives};

    fn objects() -> Vec<SceneObject> {
        let mats = Materials::builtin();
        let mut out = vec![];
        for (name, x) in [("a", 0.0), ("b", 1.0)] {
            let mut mesh = primitives::cuboid([0.1, 0.1, 0.02], &Default::default()).unwrap();
            let pose = Isometry3::translation(x, 0.0, 0.0);
            mesh.transform(&pose);
            out.push(SceneObject {
                name: name.into(),
                link_pose: pose,
                mesh,
                material: mats.get("ceramic_tile", "test").unwrap().clone(),
                thickness: 0.004,
            });
        }
        out
    }

    fn impact(object: &str, x: f64, j: f64) -> msgs::Impact {
        msgs::Impact {
            header: Header { frame_id: WORLD.into(), ..Default::default() },
            object: object.into(),
            point: msgs::Point { x, y: 0.0, z: 0.01 },
            impulse: msgs::Vector3 { x: 0.0, y: 0.0, z: j },
            ..Default::default()
        }
    }

    #[test]
    fn validation_rejects_bad_impacts_and_picks_the_nearest_object() {
        let objs = objects();
        let refs: Vec<&SceneObject> = objs.iter().collect();
        let p = SimParams::default();
        let ok = validate(&impact("b", 1.0, -1.0), &p, &refs).unwrap();
        assert_eq!((ok.object, ok.radius), (1, p.default_radius));
        assert_eq!(validate(&impact("", 0.9, -1.0), &p, &refs).unwrap().object, 1);
        assert_eq!(validate(&impact("", 0.1, -1.0), &p, &refs).unwrap().object, 0);
        assert_eq!(validate(&impact("a", f64::NAN, 1.0), &p, &refs), Err(Rejected::NonFinite("point.x")));
        assert!(matches!(validate(&impact("a", 0.0, 1e6), &p, &refs), Err(Rejected::Impulse { .. })));
        assert_eq!(validate(&impact("zz", 0.0, 1.0), &p, &refs), Err(Rejected::UnknownObject("zz".into())));
        let mut m = impact("a", 0.0, 1.0);
        m.header.frame_id = "base_link".into();
        assert!(matches!(validate(&m, &p, &refs), Err(Rejected::Frame(_))));
        m.header.frame_id = String::new();
        m.duration = -1.0;
        assert_eq!(validate(&m, &p, &refs), Err(Rejected::Duration(-1.0)));
    }

    #[test]
    fn markers_are_split_below_the_size_limit_and_replace_the_previous_ones() {
        let mut sim = Sim::new(objects(), SimParams::default());
        let stamp = Time::from_secs(12.25);
        assert_eq!(stamp, Time { sec: 12, nanosec: 250_000_000 });
        let first = sim.all_markers(stamp);
        assert!(!first.is_empty());
        for m in &first {
            let bytes: usize = m.markers.iter().map(marker_bytes).sum();
            assert!(bytes <= MAX_MARKER_BYTES, "{bytes}");
            for k in &m.markers {
                assert_eq!((k.type_, k.action, k.frame_locked), (Marker::TRIANGLE_LIST, Marker::ADD, true));
                assert_eq!(k.points.len() % 3, 0);
                assert_eq!(k.header.frame_id, k.ns, "an intact object's marker is in its link frame");
            }
        }
        let again = pack_markers(sim.object_markers(0, stamp));
        let all: Vec<&Marker> = again.iter().flat_map(|m| &m.markers).collect();
        assert!(all.iter().any(|k| k.action == Marker::DELETE && k.id == 0));
        assert!(all.iter().any(|k| k.action == Marker::ADD && k.id > 0));
        let tf = sim.tf(stamp);
        assert_eq!(tf.transforms.len(), 2);
        assert_eq!(tf.transforms[1].transform.translation.x, 1.0);
    }

    #[test]
    fn an_impact_breaks_an_object_into_fragments_that_keep_its_mass() {
        let params = SimParams { window: 5e-4, ..Default::default() };
        let mut sim = Sim::new(objects(), params.clone());
        sim.objects[0].breakable = Some(sim.objects[0].object.build().unwrap());
        let mass = sim.objects[0].breakable.as_ref().unwrap().sim.model.total_mass();
        let refs: Vec<&SceneObject> = sim.objects.iter().map(|o| &o.object).collect();
        let v = validate(&impact("a", 0.0, -2.0), &params, &refs).unwrap();
        let counters = Counters::default();
        let out = sim.apply(&v, &counters).unwrap();
        let frags = out
            .iter()
            .find_map(|m| if let Outgoing::Fragments(f) = m { Some(f.clone()) } else { None })
            .unwrap();
        let sum: f64 = frags.fragments.iter().map(|f| f.mass).sum();
        assert!(((sum - mass) / mass).abs() < 1e-9, "{sum} vs {mass}");
        assert!(frags.fragments.iter().all(|f| f.mass > 0.0 && f.frame_id.starts_with("a/fragment_")));
        let tf = sim.tf(Time::default());
        for f in &frags.fragments {
            assert!(tf
                .transforms
                .iter()
                .any(|t| t.child_frame_id == f.frame_id && t.header.frame_id == WORLD));
        }
        assert_eq!(counters.impacts_applied.load(Ordering::Relaxed), 1);
    }
}
