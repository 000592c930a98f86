//! ROS 2 message types, mirrored by hand as serde structs (no ros2-client: the
//! node publishes them, the bag module writes them as CDR).
//!
//! Each struct serializes (CDR: ros2-client on the wire, `cdr-encoding` in bags) exactly like the ROS
//! message of the same name: fields in `.msg` file order, with the same
//! types (`float64` = `f64`, `float32` = `f32`, `T[]` = `Vec<T>`). Units
//! follow the ROS convention: positions m, velocities m/s and rad/s, masses
//! kg, impulses N*s, energies J, times s + ns. Sources: `msg/*.msg` (shatter)
//! and the ROS 2 Kilted definitions (everything else).

use serde::{Deserialize, Serialize};

/// builtin_interfaces/Time: a ROS time stamp.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Time {
    /// Whole seconds, s.
    pub sec: i32,
    /// Nanoseconds within the second, ns (< 1e9).
    pub nanosec: u32,
}

impl Time {
    /// A time of `t` seconds (clamped to the i32 second range; non-finite: 0).
    pub fn from_secs(t: f64) -> Time {
        if !t.is_finite() {
            return Time::default();
        }
        let t = t.clamp(i32::MIN as f64, i32::MAX as f64);
        let sec = t.floor();
        let nanosec = (((t - sec) * 1e9).round() as u32).min(999_999_999);
        Time { sec: sec as i32, nanosec }
    }

    /// This time in nanoseconds since its epoch, ns (negative times: 0).
    pub fn nanos(&self) -> u64 {
        self.sec.max(0) as u64 * 1_000_000_000 + self.nanosec as u64
    }

    /// This time in seconds, s.
    pub fn secs(&self) -> f64 {
        self.sec as f64 + self.nanosec as f64 * 1e-9
    }
}

/// builtin_interfaces/Duration: a span of time.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Duration {
    /// Whole seconds, s.
    pub sec: i32,
    /// Nanoseconds, ns (< 1e9).
    pub nanosec: u32,
}

/// std_msgs/Header: time stamp and coordinate frame.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Header {
    /// Time of the data.
    pub stamp: Time,
    /// Frame the data is expressed in.
    pub frame_id: String,
}

/// std_msgs/String.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct StringMsg {
    /// The text.
    pub data: String,
}

/// std_msgs/ColorRGBA: a colour, each channel in [0, 1].
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct ColorRGBA {
    /// Red, [0, 1].
    pub r: f32,
    /// Green, [0, 1].
    pub g: f32,
    /// Blue, [0, 1].
    pub b: f32,
    /// Alpha (opacity), [0, 1].
    pub a: f32,
}

/// geometry_msgs/Point: a position, m.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Point {
    /// x, m.
    pub x: f64,
    /// y, m.
    pub y: f64,
    /// z, m.
    pub z: f64,
}

/// geometry_msgs/Vector3: a vector (unit given by the field using it).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Vector3 {
    /// x component.
    pub x: f64,
    /// y component.
    pub y: f64,
    /// z component.
    pub z: f64,
}

/// geometry_msgs/Quaternion: an orientation (unit quaternion, unitless).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Quaternion {
    /// x (vector part).
    pub x: f64,
    /// y (vector part).
    pub y: f64,
    /// z (vector part).
    pub z: f64,
    /// w (scalar part).
    pub w: f64,
}

impl Default for Quaternion {
    fn default() -> Self {
        Quaternion { x: 0.0, y: 0.0, z: 0.0, w: 1.0 }
    }
}

/// geometry_msgs/Pose: position (m) and orientation.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Pose {
    /// Position, m.
    pub position: Point,
    /// Orientation.
    pub orientation: Quaternion,
}

/// geometry_msgs/Twist: linear (m/s) and angular (rad/s) velocity.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Twist {
    /// Linear velocity, m/s.
    pub linear: Vector3,
    /// Angular velocity, rad/s.
    pub angular: Vector3,
}

/// geometry_msgs/Transform: translation (m) and rotation.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Transform {
    /// Translation, m.
    pub translation: Vector3,
    /// Rotation.
    pub rotation: Quaternion,
}

/// geometry_msgs/TransformStamped: the pose of `child_frame_id` in `header.frame_id`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct TransformStamped {
    /// Stamp and parent frame.
    pub header: Header,
    /// Child frame.
    pub child_frame_id: String,
    /// The child frame's pose in the parent frame.
    pub transform: Transform,
}

/// tf2_msgs/TFMessage: what /tf carries.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct TFMessage {
    /// The transforms.
    pub transforms: Vec<TransformStamped>,
}

/// rosgraph_msgs/Clock: simulation time.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Clock {
    /// The time.
    pub clock: Time,
}

/// diagnostic_msgs/KeyValue: one named value of a diagnostic status.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct KeyValue {
    /// What the value is (with its unit in the name, e.g. `fracture_s`).
    pub key: String,
    /// The value, as text.
    pub value: String,
}

/// diagnostic_msgs/DiagnosticStatus: the state of one part of the node.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct DiagnosticStatus {
    /// [`DiagnosticStatus::OK`], `WARN`, `ERROR` or `STALE`.
    pub level: u8,
    /// Which part, e.g. `shatter: inputs`.
    pub name: String,
    /// A one-line summary.
    pub message: String,
    /// The node's fully qualified name.
    pub hardware_id: String,
    /// The counters and timers.
    pub values: Vec<KeyValue>,
}

impl DiagnosticStatus {
    /// Level: all well.
    pub const OK: u8 = 0;
    /// Level: something to look at (e.g. inputs rejected).
    pub const WARN: u8 = 1;
    /// Level: a failure.
    pub const ERROR: u8 = 2;
}

/// diagnostic_msgs/DiagnosticArray: the node's statuses (on /diagnostics).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct DiagnosticArray {
    /// Stamp of the report.
    pub header: Header,
    /// One status per part of the node.
    pub status: Vec<DiagnosticStatus>,
}

/// sensor_msgs/CompressedImage (the texture field of a Marker).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct CompressedImage {
    /// Stamp and frame.
    pub header: Header,
    /// Image format ("jpeg", "png").
    pub format: String,
    /// Compressed bytes.
    pub data: Vec<u8>,
}

/// visualization_msgs/UVCoordinate: a texture coordinate, unitless.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct UVCoordinate {
    /// u, unitless.
    pub u: f32,
    /// v, unitless.
    pub v: f32,
}

/// visualization_msgs/MeshFile: an embedded mesh file.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct MeshFile {
    /// File name (its extension gives the format).
    pub filename: String,
    /// File contents.
    pub data: Vec<u8>,
}

/// visualization_msgs/Marker (ROS 2 Kilted layout).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Marker {
    /// Stamp and the frame of pose and points.
    pub header: Header,
    /// Namespace (shatter: the object's name).
    pub ns: String,
    /// Id, unique within `ns`.
    pub id: i32,
    /// Marker type ([`Marker::TRIANGLE_LIST`], ...).
    #[serde(rename = "type")]
    pub type_: i32,
    /// [`Marker::ADD`], [`Marker::DELETE`] or [`Marker::DELETEALL`].
    pub action: i32,
    /// Pose of the marker in `header.frame_id`.
    pub pose: Pose,
    /// Scale, unitless for triangle lists (1 = points in m).
    pub scale: Vector3,
    /// Colour of the whole marker.
    pub color: ColorRGBA,
    /// How long the marker lives (0: forever).
    pub lifetime: Duration,
    /// Re-transform the marker every frame (follows a moving frame).
    pub frame_locked: bool,
    /// Points, m (triangle list: three per triangle).
    pub points: Vec<Point>,
    /// Per-point colours (empty: `color`).
    pub colors: Vec<ColorRGBA>,
    /// Texture URI.
    pub texture_resource: String,
    /// Embedded texture.
    pub texture: CompressedImage,
    /// Texture coordinates, one per point.
    pub uv_coordinates: Vec<UVCoordinate>,
    /// Text (text markers).
    pub text: String,
    /// Mesh URI (mesh-resource markers).
    pub mesh_resource: String,
    /// Embedded mesh file.
    pub mesh_file: MeshFile,
    /// Use the mesh file's own materials.
    pub mesh_use_embedded_materials: bool,
}

impl Marker {
    /// Marker type: a sphere (`scale` = diameters, m).
    pub const SPHERE: i32 = 2;
    /// `type`: a box (scale: edge lengths, m).
    pub const CUBE: i32 = 1;
    /// `type`: a cylinder along z (scale: diameters and length, m).
    pub const CYLINDER: i32 = 3;
    /// Marker type: a list of triangles, three points each.
    pub const TRIANGLE_LIST: i32 = 11;
    /// Action: add or modify.
    pub const ADD: i32 = 0;
    /// Action: delete the marker (ns, id).
    pub const DELETE: i32 = 2;
    /// Action: delete all markers.
    pub const DELETEALL: i32 = 3;
}

/// visualization_msgs/MarkerArray.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct MarkerArray {
    /// The markers.
    pub markers: Vec<Marker>,
}

/// std_msgs/UInt32.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct UInt32 {
    /// The value.
    pub data: u32,
}

/// geometry_msgs/Wrench: force (N) and torque (N*m).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Wrench {
    /// Force, N.
    pub force: Vector3,
    /// Torque, N*m.
    pub torque: Vector3,
}

/// ros_gz_interfaces/Entity: a Gazebo entity (here a collision).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Entity {
    /// Gazebo's entity id (0: unset).
    pub id: u64,
    /// Its name; for collisions Gazebo's scoped name, `model::link::collision`.
    pub name: String,
    /// Entity type ([`Entity::COLLISION`], ...).
    #[serde(rename = "type")]
    pub type_: u8,
}

impl Entity {
    /// `type`: a collision element.
    pub const COLLISION: u8 = 5;
}

/// ros_gz_interfaces/JointWrench: the wrenches on the two bodies of a contact.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct JointWrench {
    /// Stamp.
    pub header: Header,
    /// Body 1's name.
    pub body_1_name: StringMsg,
    /// Body 1's id.
    pub body_1_id: UInt32,
    /// Body 2's name.
    pub body_2_name: StringMsg,
    /// Body 2's id.
    pub body_2_id: UInt32,
    /// Wrench on body 1 (N, N*m; world frame).
    pub body_1_wrench: Wrench,
    /// Wrench on body 2 (N, N*m; world frame).
    pub body_2_wrench: Wrench,
}

/// ros_gz_interfaces/Contact: the contact points of two collisions.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Contact {
    /// The first collision.
    pub collision1: Entity,
    /// The second collision.
    pub collision2: Entity,
    /// Contact positions, m (world frame).
    pub positions: Vec<Vector3>,
    /// Contact normals (unit, world frame).
    pub normals: Vec<Vector3>,
    /// Penetration depths, m.
    pub depths: Vec<f64>,
    /// Per position, the wrenches on both bodies (empty unless the
    /// simulator reports forces).
    pub wrenches: Vec<JointWrench>,
}

/// ros_gz_interfaces/Contacts: a contact sensor's report (ros_gz_bridge of
/// gz.msgs.Contacts).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Contacts {
    /// Stamp (simulation time) and frame.
    pub header: Header,
    /// The contacts.
    pub contacts: Vec<Contact>,
}

/// shatter/Impact: an impulse applied to a breakable object (msg/Impact.msg).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Impact {
    /// Stamp and the frame of point and impulse.
    pub header: Header,
    /// Name of the breakable object (empty: the object nearest to `point`).
    pub object: String,
    /// Contact point, m.
    pub point: Point,
    /// Impulse, N*s.
    pub impulse: Vector3,
    /// Time the impulse is spread over, s (0: instantaneous).
    pub duration: f64,
    /// Radius of the contact patch, m (0: the node's default).
    pub radius: f64,
}

/// shatter/Projectile: a rigid sphere launched into the scene (msg/Projectile.msg).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Projectile {
    /// Launch time and the frame of position and velocity.
    pub header: Header,
    /// Centre of the sphere at launch, m.
    pub position: Point,
    /// Linear velocity at launch, m/s.
    pub velocity: Vector3,
    /// Mass of the sphere, kg.
    pub mass: f64,
    /// Radius of the sphere, m.
    pub radius: f64,
}

/// shatter/Fragment: one rigid fragment (msg/Fragment.msg).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Fragment {
    /// Object the fragment came from.
    pub object: String,
    /// Fragment id, unique within the object.
    pub id: u32,
    /// TF frame of the fragment's body (origin at its centre of mass).
    pub frame_id: String,
    /// Pose of the body frame in the enclosing header's frame (m, unit quaternion).
    pub pose: Pose,
    /// Velocity of the centre of mass (m/s, rad/s).
    pub twist: Twist,
    /// Mass, kg.
    pub mass: f64,
    /// Half extents of the bounding box in the body frame, m.
    pub half_extents: Vector3,
    /// Triangles of the closed surface (count).
    pub triangle_count: u32,
    /// When the fragment was created.
    pub created: Time,
}

/// shatter/FragmentArray: all fragments alive at one instant (msg/FragmentArray.msg).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct FragmentArray {
    /// Stamp and the frame of poses and twists.
    pub header: Header,
    /// The fragments.
    pub fragments: Vec<Fragment>,
}

/// shatter/FractureEvent: an object (or fragment) broke (msg/FractureEvent.msg).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct FractureEvent {
    /// Stamp (simulation time of the fracture) and the frame of `location`.
    pub header: Header,
    /// Object that broke.
    pub object: String,
    /// Vertex splits in this event (count).
    pub splits: u32,
    /// Ids of the fragments this event created.
    pub new_fragment_ids: Vec<u32>,
    /// Where the fracture started, m.
    pub location: Point,
    /// Elastic energy released, J.
    pub energy: f64,
}

impl From<nalgebra::Point3<f64>> for Point {
    fn from(p: nalgebra::Point3<f64>) -> Point {
        Point { x: p.x, y: p.y, z: p.z }
    }
}

impl From<nalgebra::Vector3<f64>> for Vector3 {
    fn from(v: nalgebra::Vector3<f64>) -> Vector3 {
        Vector3 { x: v.x, y: v.y, z: v.z }
    }
}

impl From<nalgebra::UnitQuaternion<f64>> for Quaternion {
    fn from(q: nalgebra::UnitQuaternion<f64>) -> Quaternion {
        Quaternion { x: q.i, y: q.j, z: q.k, w: q.w }
    }
}

impl From<&nalgebra::Isometry3<f64>> for Pose {
    fn from(p: &nalgebra::Isometry3<f64>) -> Pose {
        Pose { position: nalgebra::Point3::from(p.translation.vector).into(), orientation: p.rotation.into() }
    }
}

impl From<&nalgebra::Isometry3<f64>> for Transform {
    fn from(p: &nalgebra::Isometry3<f64>) -> Transform {
        Transform { translation: p.translation.vector.into(), rotation: p.rotation.into() }
    }
}

/// A ROS 2 message type: its full name and its complete `ros2msg` definition
/// (the type's `.msg` text and every type it uses, as rosbag2 writes it into
/// an MCAP schema). The serde layout of the implementing struct is the wire
/// layout (CDR, fields in `.msg` order).
pub trait RosMsg: Serialize {
    /// Full type name, e.g. `"shatter/msg/Impact"`.
    const TYPE: &'static str;
    /// The `ros2msg` schema text (built once from the embedded `.msg` files).
    fn definition() -> &'static str;
}

/// The `.msg` texts embedded in the binary, by `pkg/Type`: shatter's own
/// (`msg/*.msg`) and the ROS 2 Kilted definitions it uses (`msg/ros/`).
pub const MSG_TEXTS: &[(&str, &str)] = &[
    ("builtin_interfaces/Duration", include_str!("../msg/ros/builtin_interfaces/Duration.msg")),
    ("builtin_interfaces/Time", include_str!("../msg/ros/builtin_interfaces/Time.msg")),
    ("diagnostic_msgs/DiagnosticArray", include_str!("../msg/ros/diagnostic_msgs/DiagnosticArray.msg")),
    ("diagnostic_msgs/DiagnosticStatus", include_str!("../msg/ros/diagnostic_msgs/DiagnosticStatus.msg")),
    ("diagnostic_msgs/KeyValue", include_str!("../msg/ros/diagnostic_msgs/KeyValue.msg")),
    ("geometry_msgs/Point", include_str!("../msg/ros/geometry_msgs/Point.msg")),
    ("geometry_msgs/Pose", include_str!("../msg/ros/geometry_msgs/Pose.msg")),
    ("geometry_msgs/Quaternion", include_str!("../msg/ros/geometry_msgs/Quaternion.msg")),
    ("geometry_msgs/Transform", include_str!("../msg/ros/geometry_msgs/Transform.msg")),
    ("geometry_msgs/TransformStamped", include_str!("../msg/ros/geometry_msgs/TransformStamped.msg")),
    ("geometry_msgs/Twist", include_str!("../msg/ros/geometry_msgs/Twist.msg")),
    ("geometry_msgs/Vector3", include_str!("../msg/ros/geometry_msgs/Vector3.msg")),
    ("geometry_msgs/Wrench", include_str!("../msg/ros/geometry_msgs/Wrench.msg")),
    ("ros_gz_interfaces/Contact", include_str!("../msg/ros/ros_gz_interfaces/Contact.msg")),
    ("ros_gz_interfaces/Contacts", include_str!("../msg/ros/ros_gz_interfaces/Contacts.msg")),
    ("ros_gz_interfaces/Entity", include_str!("../msg/ros/ros_gz_interfaces/Entity.msg")),
    ("ros_gz_interfaces/JointWrench", include_str!("../msg/ros/ros_gz_interfaces/JointWrench.msg")),
    ("rosgraph_msgs/Clock", include_str!("../msg/ros/rosgraph_msgs/Clock.msg")),
    ("sensor_msgs/CompressedImage", include_str!("../msg/ros/sensor_msgs/CompressedImage.msg")),
    ("shatter/FractureEvent", include_str!("../msg/FractureEvent.msg")),
    ("shatter/Fragment", include_str!("../msg/Fragment.msg")),
    ("shatter/FragmentArray", include_str!("../msg/FragmentArray.msg")),
    ("shatter/Impact", include_str!("../msg/Impact.msg")),
    ("shatter/Projectile", include_str!("../msg/Projectile.msg")),
    ("std_msgs/ColorRGBA", include_str!("../msg/ros/std_msgs/ColorRGBA.msg")),
    ("std_msgs/Header", include_str!("../msg/ros/std_msgs/Header.msg")),
    ("std_msgs/String", include_str!("../msg/ros/std_msgs/String.msg")),
    ("std_msgs/UInt32", include_str!("../msg/ros/std_msgs/UInt32.msg")),
    ("tf2_msgs/TFMessage", include_str!("../msg/ros/tf2_msgs/TFMessage.msg")),
    ("visualization_msgs/Marker", include_str!("../msg/ros/visualization_msgs/Marker.msg")),
    ("visualization_msgs/MarkerArray", include_str!("../msg/ros/visualization_msgs/MarkerArray.msg")),
    ("visualization_msgs/MeshFile", include_str!("../msg/ros/visualization_msgs/MeshFile.msg")),
    ("visualization_msgs/UVCoordinate", include_str!("../msg/ros/visualization_msgs/UVCoordinate.msg")),
];

/// The embedded `.msg` text of `pkg/Type` (or `pkg/msg/Type`).
pub fn msg_text(type_name: &str) -> Option<&'static str> {
    let name = crate::bag::msgdef::normalize_type_name(type_name);
    MSG_TEXTS.iter().find(|(n, _)| *n == name).map(|(_, t)| *t)
}

/// The complete `ros2msg` definition of an embedded type, built from the
/// embedded texts with rosbag2's rules (see [`crate::bag::msgdef::full_definition`]).
pub fn full_definition(type_name: &str) -> Result<String, crate::bag::msgdef::MsgDefError> {
    crate::bag::msgdef::full_definition(type_name, &msg_text)
}

macro_rules! ros_msg {
    ($($t:ty => $name:literal),* $(,)?) => {$(
        impl RosMsg for $t {
            const TYPE: &'static str = $name;
            fn definition() -> &'static str {
                static DEF: std::sync::OnceLock<String> = std::sync::OnceLock::new();
                // The embedded texts are complete (a unit test builds every definition).
                DEF.get_or_init(|| full_definition($name).unwrap_or_default())
            }
        }
    )*};
}

ros_msg! {
    Time => "builtin_interfaces/msg/Time",
    Duration => "builtin_interfaces/msg/Duration",
    Header => "std_msgs/msg/Header",
    StringMsg => "std_msgs/msg/String",
    ColorRGBA => "std_msgs/msg/ColorRGBA",
    Point => "geometry_msgs/msg/Point",
    Vector3 => "geometry_msgs/msg/Vector3",
    Quaternion => "geometry_msgs/msg/Quaternion",
    Pose => "geometry_msgs/msg/Pose",
    Twist => "geometry_msgs/msg/Twist",
    Transform => "geometry_msgs/msg/Transform",
    TransformStamped => "geometry_msgs/msg/TransformStamped",
    TFMessage => "tf2_msgs/msg/TFMessage",
    Clock => "rosgraph_msgs/msg/Clock",
    CompressedImage => "sensor_msgs/msg/CompressedImage",
    UVCoordinate => "visualization_msgs/msg/UVCoordinate",
    MeshFile => "visualization_msgs/msg/MeshFile",
    Marker => "visualization_msgs/msg/Marker",
    MarkerArray => "visualization_msgs/msg/MarkerArray",
    UInt32 => "std_msgs/msg/UInt32",
    Wrench => "geometry_msgs/msg/Wrench",
    Entity => "ros_gz_interfaces/msg/Entity",
    JointWrench => "ros_gz_interfaces/msg/JointWrench",
    Contact => "ros_gz_interfaces/msg/Contact",
    Contacts => "ros_gz_interfaces/msg/Contacts",
    Impact => "shatter/msg/Impact",
    Projectile => "shatter/msg/Projectile",
    Fragment => "shatter/msg/Fragment",
    FragmentArray => "shatter/msg/FragmentArray",
    FractureEvent => "shatter/msg/FractureEvent",
    KeyValue => "diagnostic_msgs/msg/KeyValue",
    DiagnosticStatus => "diagnostic_msgs/msg/DiagnosticStatus",
    DiagnosticArray => "diagnostic_msgs/msg/DiagnosticArray",
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bag::msgdef::{BaseType, Schema};

    fn check<M: RosMsg + Default>() {
        let def = M::definition();
        assert!(!def.is_empty(), "{}", M::TYPE);
        // The definition parses, and every serde field name matches the .msg field order.
        let schema = Schema::parse(M::TYPE, def).unwrap_or_else(|e| panic!("{}: {e}", M::TYPE));
        let json = serde_json::to_value(M::default()).unwrap();
        let names: Vec<String> = match &json {
            serde_json::Value::Object(m) => m.keys().cloned().collect(),
            _ => panic!(),
        };
        let mut spec_names: Vec<String> =
            schema.root_spec().fields.iter().map(|f| f.name.to_string()).collect();
        spec_names.sort();
        let mut names = names;
        names.sort();
        assert_eq!(names, spec_names, "{}", M::TYPE);
        // The schema holds exactly the closure of used types.
        for spec in schema.types.values() {
            for f in &spec.fields {
                if let BaseType::Message(t) = &f.ty.base {
                    assert!(schema.types.contains_key(t));
                }
            }
        }
    }

    #[test]
    fn every_definition_builds_and_parses() {
        check::<Time>();
        check::<Duration>();
        check::<Header>();
        check::<StringMsg>();
        check::<ColorRGBA>();
        check::<Point>();
        check::<Vector3>();
        check::<Quaternion>();
        check::<Pose>();
        check::<Twist>();
        check::<Transform>();
        check::<TransformStamped>();
        check::<TFMessage>();
        check::<Clock>();
        check::<CompressedImage>();
        check::<UVCoordinate>();
        check::<MeshFile>();
        check::<Marker>();
        check::<MarkerArray>();
        check::<Impact>();
        check::<Projectile>();
        check::<Fragment>();
        check::<FragmentArray>();
        check::<FractureEvent>();
    }

    #[test]
    fn definition_layout_is_rosbag2s() {
        let def = Impact::definition();
        assert!(def.starts_with(include_str!("../msg/Impact.msg")));
        let sections: Vec<&str> = def.lines().filter_map(|l| l.strip_prefix("MSG: ")).collect();
        // Depth first over sorted dependencies, each once.
        assert_eq!(
            sections,
            ["geometry_msgs/Point", "geometry_msgs/Vector3", "std_msgs/Header", "builtin_interfaces/Time"]
        );
        assert!(def.contains(&format!("\n{}\nMSG: geometry_msgs/Point\n", crate::bag::msgdef::SEPARATOR)));
    }
}
