//! Typed ROS 2 messages as plain structs, converted from schema-decoded [`Struct`]s (so
//! definition variants with extra fields or other numeric widths still convert) and encoded to
//! CDR for writing. They also derive serde in the field order of their `.msg` definitions
//! (nested structs flattened where CDR lays them out the same), so a serde CDR codec (a DDS
//! client such as `ros2-client`) publishes and takes them as they are.

pub use bytes::Bytes;
use serde::{Deserialize, Serialize};

use crate::cdr::{CdrWriter, Struct, Value};
use crate::error::DecodeError;

/// Serde for `float64[36]` (fixed: no length on the wire, as CDR lays out arrays).
mod fixed36 {
    use serde::de::{Error, SeqAccess, Visitor};
    use serde::ser::SerializeTuple;
    use serde::{Deserializer, Serializer};

    pub fn serialize<S: Serializer>(v: &[f64; 36], s: S) -> Result<S::Ok, S::Error> {
        let mut t = s.serialize_tuple(36)?;
        for x in v {
            t.serialize_element(x)?;
        }
        t.end()
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<[f64; 36], D::Error> {
        struct V;
        impl<'de> Visitor<'de> for V {
            type Value = [f64; 36];
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("36 float64 values")
            }
            fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<[f64; 36], A::Error> {
                let mut out = [0.0; 36];
                for (i, slot) in out.iter_mut().enumerate() {
                    *slot = seq
                        .next_element()?
                        .ok_or_else(|| A::Error::invalid_length(i, &self))?;
                }
                Ok(out)
            }
        }
        d.deserialize_tuple(36, V)
    }
}

/// Serde for `uint8[]` payloads as one byte string (CDR: a length, then the bytes).
mod byte_seq {
    use bytes::Bytes;
    use serde::de::{SeqAccess, Visitor};
    use serde::{Deserializer, Serializer};

    pub fn serialize<S: Serializer>(v: &Bytes, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_bytes(v)
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Bytes, D::Error> {
        struct V;
        impl<'de> Visitor<'de> for V {
            type Value = Bytes;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("a byte sequence")
            }
            fn visit_bytes<E>(self, v: &[u8]) -> Result<Bytes, E> {
                Ok(Bytes::copy_from_slice(v))
            }
            fn visit_byte_buf<E>(self, v: Vec<u8>) -> Result<Bytes, E> {
                Ok(Bytes::from(v))
            }
            fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Bytes, A::Error> {
                let mut out = Vec::with_capacity(seq.size_hint().unwrap_or(0).min(1 << 24));
                while let Some(b) = seq.next_element::<u8>()? {
                    out.push(b);
                }
                Ok(Bytes::from(out))
            }
        }
        d.deserialize_byte_buf(V)
    }
}

/// A ROS 2 message type that converts from a decoded [`Struct`] and encodes to CDR.
pub trait RosMessage: Sized {
    /// The canonical type name, `pkg/msg/Type`.
    const TYPE_NAME: &'static str;
    /// Converts a schema-decoded message, consuming it (no copies of arrays or strings).
    fn from_owned(s: Struct) -> Result<Self, DecodeError>;
    /// Converts a borrowed schema-decoded message.
    fn from_struct(s: &Struct) -> Result<Self, DecodeError> {
        Self::from_owned(s.clone())
    }
    /// Appends the CDR fields (no encapsulation header) to `w`.
    fn encode(&self, w: &mut CdrWriter);
    /// The whole CDR message, little endian, with its encapsulation header.
    fn to_cdr(&self) -> Vec<u8> {
        let mut w = CdrWriter::new(true);
        self.encode(&mut w);
        w.into_bytes()
    }
}

/// Field access that moves values out, with errors naming the type and field.
struct Fields {
    s: Struct,
    /// Where the next lookup starts: conversions read fields in declaration order.
    hint: std::cell::Cell<usize>,
}

impl Fields {
    fn err(&self, field: &str, problem: impl Into<String>) -> DecodeError {
        DecodeError::Field {
            type_name: self.s.def.name.clone(),
            field: field.to_string(),
            problem: problem.into(),
        }
    }
    fn new(s: Struct) -> Fields {
        Fields {
            s,
            hint: std::cell::Cell::new(0),
        }
    }
    fn index(&self, f: &str) -> Option<usize> {
        let fields = &self.s.def.fields;
        let h = self.hint.get();
        let i = if fields.get(h).is_some_and(|d| d.name == f) {
            Some(h)
        } else {
            self.s.def.field_index(f)
        };
        if let Some(i) = i {
            self.hint.set(i + 1);
        }
        i
    }
    fn has(&self, f: &str) -> bool {
        self.s.def.field_index(f).is_some()
    }
    fn get(&self, f: &str) -> Result<&Value, DecodeError> {
        match self.index(f) {
            Some(i) => Ok(&self.s.values[i]),
            None => Err(self.err(f, "missing from the schema")),
        }
    }
    fn take(&mut self, f: &str) -> Result<Value, DecodeError> {
        match self.index(f) {
            Some(i) => Ok(std::mem::replace(&mut self.s.values[i], Value::Bool(false))),
            None => Err(self.err(f, "missing from the schema")),
        }
    }
    fn f64(&self, f: &str) -> Result<f64, DecodeError> {
        let v = self.get(f)?;
        v.as_f64()
            .ok_or_else(|| self.err(f, format!("expected a number, found {}", v.kind())))
    }
    fn f32(&self, f: &str) -> Result<f32, DecodeError> {
        Ok(self.f64(f)? as f32)
    }
    fn int<T: TryFrom<i64>>(&self, f: &str) -> Result<T, DecodeError> {
        let v = self.get(f)?;
        let i = v
            .as_i64()
            .ok_or_else(|| self.err(f, format!("expected an integer, found {}", v.kind())))?;
        T::try_from(i).map_err(|_| self.err(f, format!("value {i} out of range")))
    }
    fn bool(&self, f: &str) -> Result<bool, DecodeError> {
        match self.get(f)? {
            Value::Bool(b) => Ok(*b),
            v => v
                .as_i64()
                .map(|i| i != 0)
                .ok_or_else(|| self.err(f, format!("expected bool, found {}", v.kind()))),
        }
    }
    fn string(&mut self, f: &str) -> Result<String, DecodeError> {
        match self.take(f)? {
            Value::String(s) => Ok(s),
            v => Err(self.err(f, format!("expected string, found {}", v.kind()))),
        }
    }
    fn strukt(&mut self, f: &str) -> Result<Fields, DecodeError> {
        match self.take(f)? {
            Value::Struct(s) => Ok(Fields::new(s)),
            v => Err(self.err(f, format!("expected a message, found {}", v.kind()))),
        }
    }
    fn sub<T: Sub>(&mut self, f: &str) -> Result<T, DecodeError> {
        T::from_owned(self.strukt(f)?.s)
    }
    fn bytes(&mut self, f: &str) -> Result<Bytes, DecodeError> {
        match self.take(f)? {
            Value::Bytes(b) => Ok(b),
            Value::Array(a) => a
                .iter()
                .map(|v| {
                    v.as_i64()
                        .map(|i| i as u8)
                        .ok_or_else(|| self.err(f, "expected bytes"))
                })
                .collect(),
            v => Err(self.err(f, format!("expected uint8[], found {}", v.kind()))),
        }
    }
    fn f64s(&mut self, f: &str) -> Result<Vec<f64>, DecodeError> {
        match self.take(f)? {
            Value::F64s(v) => Ok(v),
            Value::F32s(v) => Ok(v.iter().map(|&x| x as f64).collect()),
            Value::Array(a) => a
                .iter()
                .map(|v| v.as_f64().ok_or_else(|| self.err(f, "expected numbers")))
                .collect(),
            v => Err(self.err(f, format!("expected a number array, found {}", v.kind()))),
        }
    }
    fn f32s(&mut self, f: &str) -> Result<Vec<f32>, DecodeError> {
        match self.take(f)? {
            Value::F32s(v) => Ok(v),
            Value::F64s(v) => Ok(v.into_iter().map(|x| x as f32).collect()),
            Value::Array(a) => a
                .iter()
                .map(|v| {
                    v.as_f64()
                        .map(|x| x as f32)
                        .ok_or_else(|| self.err(f, "expected numbers"))
                })
                .collect(),
            v => Err(self.err(f, format!("expected a number array, found {}", v.kind()))),
        }
    }
    fn fixed<const N: usize>(&mut self, f: &str) -> Result<[f64; N], DecodeError> {
        let v = self.f64s(f)?;
        v.try_into()
            .map_err(|v: Vec<f64>| self.err(f, format!("expected {N} numbers, found {}", v.len())))
    }
    fn list<T: Sub>(&mut self, f: &str) -> Result<Vec<T>, DecodeError> {
        match self.take(f)? {
            Value::Array(a) => a
                .into_iter()
                .map(|v| match v {
                    Value::Struct(s) => T::from_owned(s),
                    other => Err(self.err(f, format!("expected messages, found {}", other.kind()))),
                })
                .collect(),
            v => Err(self.err(f, format!("expected a message array, found {}", v.kind()))),
        }
    }
}

/// A nested message type (converted from a [`Struct`] and encoded inline).
pub trait Sub: Sized {
    /// Converts from a decoded nested message, consuming it.
    fn from_owned(s: Struct) -> Result<Self, DecodeError>;
    /// Appends its CDR fields.
    fn encode(&self, w: &mut CdrWriter);
}

macro_rules! message {
    ($t:ty, $name:literal) => {
        impl RosMessage for $t {
            const TYPE_NAME: &'static str = $name;
            fn from_owned(s: Struct) -> Result<Self, DecodeError> {
                <$t as Sub>::from_owned(s)
            }
            fn encode(&self, w: &mut CdrWriter) {
                <$t as Sub>::encode(self, w)
            }
        }
    };
}

/// `builtin_interfaces/Time` (also used for `Duration`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
pub struct Time {
    /// Seconds.
    pub sec: i32,
    /// Nanoseconds, 0..1e9.
    pub nanosec: u32,
}

impl Time {
    /// Nanoseconds since the epoch (0 for negative times).
    pub fn nanos(&self) -> u64 {
        (self.sec.max(0) as u64) * 1_000_000_000 + self.nanosec as u64
    }
    /// From nanoseconds since the epoch.
    pub fn from_nanos(ns: u64) -> Time {
        Time {
            sec: (ns / 1_000_000_000) as i32,
            nanosec: (ns % 1_000_000_000) as u32,
        }
    }
    /// Seconds as a float.
    pub fn seconds(&self) -> f64 {
        self.sec as f64 + self.nanosec as f64 * 1e-9
    }
}

impl Sub for Time {
    fn from_owned(s: Struct) -> Result<Self, DecodeError> {
        let f = Fields::new(s);
        // ROS 1 style `secs`/`nsecs` variants also convert.
        let sec = if f.has("sec") {
            f.int("sec")?
        } else {
            f.int("secs")?
        };
        let nanosec = if f.has("nanosec") {
            f.int("nanosec")?
        } else {
            f.int("nsecs")?
        };
        Ok(Time { sec, nanosec })
    }
    fn encode(&self, w: &mut CdrWriter) {
        w.i32(self.sec);
        w.u32(self.nanosec);
    }
}

/// `std_msgs/Header`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Header {
    /// Acquisition time.
    pub stamp: Time,
    /// Coordinate frame of the data.
    pub frame_id: String,
}

impl Header {
    /// A header in `frame_id`, stamped `stamp_ns` nanoseconds.
    pub fn new(frame_id: &str, stamp_ns: u64) -> Self {
        Header {
            stamp: Time::from_nanos(stamp_ns),
            frame_id: frame_id.to_string(),
        }
    }
}

impl Sub for Header {
    fn from_owned(s: Struct) -> Result<Self, DecodeError> {
        let mut f = Fields::new(s);
        Ok(Header {
            stamp: f.sub("stamp")?,
            frame_id: f.string("frame_id")?,
        })
    }
    fn encode(&self, w: &mut CdrWriter) {
        self.stamp.encode(w);
        w.string(&self.frame_id);
    }
}

/// `geometry_msgs/Vector3` and `geometry_msgs/Point`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Vector3 {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
}

impl Sub for Vector3 {
    fn from_owned(s: Struct) -> Result<Self, DecodeError> {
        let f = Fields::new(s);
        Ok(Vector3 {
            x: f.f64("x")?,
            y: f.f64("y")?,
            z: f.f64("z")?,
        })
    }
    fn encode(&self, w: &mut CdrWriter) {
        w.f64(self.x);
        w.f64(self.y);
        w.f64(self.z);
    }
}

/// `geometry_msgs/Point` (same layout as [`Vector3`]).
pub type Point = Vector3;

/// `geometry_msgs/Quaternion`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Quaternion {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
    /// w.
    pub w: f64,
}

impl Default for Quaternion {
    fn default() -> Self {
        Quaternion {
            x: 0.0,
            y: 0.0,
            z: 0.0,
            w: 1.0,
        }
    }
}

impl Sub for Quaternion {
    fn from_owned(s: Struct) -> Result<Self, DecodeError> {
        let f = Fields::new(s);
        Ok(Quaternion {
            x: f.f64("x")?,
            y: f.f64("y")?,
            z: f.f64("z")?,
            w: f.f64("w")?,
        })
    }
    fn encode(&self, w: &mut CdrWriter) {
        w.f64(self.x);
        w.f64(self.y);
        w.f64(self.z);
        w.f64(self.w);
    }
}

/// `geometry_msgs/Pose`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Pose {
    /// Position.
    pub position: Point,
    /// Orientation.
    pub orientation: Quaternion,
}

impl Sub for Pose {
    fn from_owned(s: Struct) -> Result<Self, DecodeError> {
        let mut f = Fields::new(s);
        Ok(Pose {
            position: f.sub("position")?,
            orientation: f.sub("orientation")?,
        })
    }
    fn encode(&self, w: &mut CdrWriter) {
        self.position.encode(w);
        self.orientation.encode(w);
    }
}

/// `geometry_msgs/PoseStamped`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct PoseStamped {
    /// Header.
    pub header: Header,
    /// Pose in `header.frame_id`.
    pub pose: Pose,
}

impl Sub for PoseStamped {
    fn from_owned(s: Struct) -> Result<Self, DecodeError> {
        let mut f = Fields::new(s);
        Ok(PoseStamped {
            header: f.sub("header")?,
            pose: f.sub("pose")?,
        })
    }
    fn encode(&self, w: &mut CdrWriter) {
        self.header.encode(w);
        self.pose.encode(w);
    }
}
message!(PoseStamped, "geometry_msgs/msg/PoseStamped");

/// `geometry_msgs/Twist`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Twist {
    /// Linear velocity.
    pub linear: Vector3,
    /// Angular velocity.
    pub angular: Vector3,
}

impl Sub for Twist {
    fn from_owned(s: Struct) -> Result<Self, DecodeError> {
        let mut f = Fields::new(s);
        Ok(Twist {
            linear: f.sub("linear")?,
            angular: f.sub("angular")?,
        })
    }
    fn encode(&self, w: &mut CdrWriter) {
        self.linear.encode(w);
        self.angular.encode(w);
    }
}

/// `nav_msgs/Odometry`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Odometry {
    /// Header (`frame_id` is the parent frame, e.g. `odom`).
    pub header: Header,
    /// The child frame (e.g. `base_link`).
    pub child_frame_id: String,
    /// Pose of the child in the parent frame.
    pub pose: Pose,
    /// Row-major 6x6 pose covariance.
    #[serde(with = "fixed36")]
    pub pose_covariance: [f64; 36],
    /// Twist in the child frame.
    pub twist: Twist,
    /// Row-major 6x6 twist covariance.
    #[serde(with = "fixed36")]
    pub twist_covariance: [f64; 36],
}

impl Default for Odometry {
    fn default() -> Self {
        Odometry {
            header: Header::default(),
            child_frame_id: String::new(),
            pose: Pose::default(),
            pose_covariance: [0.0; 36],
            twist: Twist::default(),
            twist_covariance: [0.0; 36],
        }
    }
}

impl Sub for Odometry {
    fn from_owned(s: Struct) -> Result<Self, DecodeError> {
        let mut f = Fields::new(s);
        let mut p = f.strukt("pose")?;
        let mut t = f.strukt("twist")?;
        Ok(Odometry {
            header: f.sub("header")?,
            child_frame_id: f.string("child_frame_id")?,
            pose: p.sub("pose")?,
            pose_covariance: p.fixed("covariance")?,
            twist: t.sub("twist")?,
            twist_covariance: t.fixed("covariance")?,
        })
    }
    fn encode(&self, w: &mut CdrWriter) {
        self.header.encode(w);
        w.string(&self.child_frame_id);
        self.pose.encode(w);
        w.f64s(&self.pose_covariance, true);
        self.twist.encode(w);
        w.f64s(&self.twist_covariance, true);
    }
}
message!(Odometry, "nav_msgs/msg/Odometry");

/// `geometry_msgs/Transform`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Transform {
    /// Translation.
    pub translation: Vector3,
    /// Rotation.
    pub rotation: Quaternion,
}

impl Sub for Transform {
    fn from_owned(s: Struct) -> Result<Self, DecodeError> {
        let mut f = Fields::new(s);
        Ok(Transform {
            translation: f.sub("translation")?,
            rotation: f.sub("rotation")?,
        })
    }
    fn encode(&self, w: &mut CdrWriter) {
        self.translation.encode(w);
        self.rotation.encode(w);
    }
}

/// `geometry_msgs/TransformStamped`: `header.frame_id` is the parent, the transform is
/// `parent_from_child`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct TransformStamped {
    /// Header (parent frame, stamp).
    pub header: Header,
    /// The child frame.
    pub child_frame_id: String,
    /// `parent_from_child`.
    pub transform: Transform,
}

impl Sub for TransformStamped {
    fn from_owned(s: Struct) -> Result<Self, DecodeError> {
        let mut f = Fields::new(s);
        Ok(TransformStamped {
            header: f.sub("header")?,
            child_frame_id: f.string("child_frame_id")?,
            transform: f.sub("transform")?,
        })
    }
    fn encode(&self, w: &mut CdrWriter) {
        self.header.encode(w);
        w.string(&self.child_frame_id);
        self.transform.encode(w);
    }
}
message!(TransformStamped, "geometry_msgs/msg/TransformStamped");

/// `tf2_msgs/TFMessage` (`/tf`, `/tf_static`).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct TfMessage {
    /// The transforms.
    pub transforms: Vec<TransformStamped>,
}

impl Sub for TfMessage {
    fn from_owned(s: Struct) -> Result<Self, DecodeError> {
        Ok(TfMessage {
            transforms: Fields::new(s).list("transforms")?,
        })
    }
    fn encode(&self, w: &mut CdrWriter) {
        w.count(self.transforms.len());
        for t in &self.transforms {
            Sub::encode(t, w);
        }
    }
}
message!(TfMessage, "tf2_msgs/msg/TFMessage");

/// `sensor_msgs/PointField`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct PointField {
    /// Field name (`x`, `intensity`, …).
    pub name: String,
    /// Byte offset within a point.
    pub offset: u32,
    /// Datatype code (1 INT8 … 8 FLOAT64).
    pub datatype: u8,
    /// Number of elements.
    pub count: u32,
}

impl Sub for PointField {
    fn from_owned(s: Struct) -> Result<Self, DecodeError> {
        let mut f = Fields::new(s);
        Ok(PointField {
            name: f.string("name")?,
            offset: f.int("offset")?,
            datatype: f.int("datatype")?,
            count: f.int("count")?,
        })
    }
    fn encode(&self, w: &mut CdrWriter) {
        w.string(&self.name);
        w.u32(self.offset);
        w.u8(self.datatype);
        w.u32(self.count);
    }
}

/// `sensor_msgs/PointCloud2`; [`PointCloud2::points`] unpacks the binary data.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct PointCloud2 {
    /// Header.
    pub header: Header,
    /// Rows (1 for unorganised clouds).
    pub height: u32,
    /// Points per row.
    pub width: u32,
    /// Field layout.
    pub fields: Vec<PointField>,
    /// Whether the data is big endian.
    pub is_bigendian: bool,
    /// Bytes per point.
    pub point_step: u32,
    /// Bytes per row.
    pub row_step: u32,
    /// The packed points.
    #[serde(with = "byte_seq")]
    pub data: Bytes,
    /// True when no point is invalid.
    pub is_dense: bool,
}

impl Sub for PointCloud2 {
    fn from_owned(s: Struct) -> Result<Self, DecodeError> {
        let mut f = Fields::new(s);
        Ok(PointCloud2 {
            header: f.sub("header")?,
            height: f.int("height")?,
            width: f.int("width")?,
            fields: f.list("fields")?,
            is_bigendian: f.bool("is_bigendian")?,
            point_step: f.int("point_step")?,
            row_step: f.int("row_step")?,
            data: f.bytes("data")?,
            is_dense: f.bool("is_dense")?,
        })
    }
    fn encode(&self, w: &mut CdrWriter) {
        self.header.encode(w);
        w.u32(self.height);
        w.u32(self.width);
        w.count(self.fields.len());
        for fl in &self.fields {
            fl.encode(w);
        }
        w.bool(self.is_bigendian);
        w.u32(self.point_step);
        w.u32(self.row_step);
        w.bytes(&self.data);
        w.bool(self.is_dense);
    }
}
message!(PointCloud2, "sensor_msgs/msg/PointCloud2");

/// `sensor_msgs/LaserScan`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct LaserScan {
    /// Header.
    pub header: Header,
    /// First beam angle (rad).
    pub angle_min: f32,
    /// Last beam angle (rad).
    pub angle_max: f32,
    /// Angle between beams (rad).
    pub angle_increment: f32,
    /// Time between beams (s).
    pub time_increment: f32,
    /// Time between scans (s).
    pub scan_time: f32,
    /// Minimum valid range (m).
    pub range_min: f32,
    /// Maximum valid range (m).
    pub range_max: f32,
    /// Ranges (m).
    pub ranges: Vec<f32>,
    /// Intensities (device units), may be empty.
    pub intensities: Vec<f32>,
}

impl Sub for LaserScan {
    fn from_owned(s: Struct) -> Result<Self, DecodeError> {
        let mut f = Fields::new(s);
        Ok(LaserScan {
            header: f.sub("header")?,
            angle_min: f.f32("angle_min")?,
            angle_max: f.f32("angle_max")?,
            angle_increment: f.f32("angle_increment")?,
            time_increment: f.f32("time_increment")?,
            scan_time: f.f32("scan_time")?,
            range_min: f.f32("range_min")?,
            range_max: f.f32("range_max")?,
            ranges: f.f32s("ranges")?,
            intensities: f.f32s("intensities")?,
        })
    }
    fn encode(&self, w: &mut CdrWriter) {
        self.header.encode(w);
        for v in [
            self.angle_min,
            self.angle_max,
            self.angle_increment,
            self.time_increment,
            self.scan_time,
            self.range_min,
            self.range_max,
        ] {
            w.f32(v);
        }
        w.f32s(&self.ranges);
        w.f32s(&self.intensities);
    }
}
message!(LaserScan, "sensor_msgs/msg/LaserScan");

/// `sensor_msgs/Image`; [`Image::decode`] turns it into pixels.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Image {
    /// Header.
    pub header: Header,
    /// Rows.
    pub height: u32,
    /// Columns.
    pub width: u32,
    /// Pixel encoding (`rgb8`, `bgr8`, `mono8`, `mono16`, `16UC1`, `32FC1`, …).
    pub encoding: String,
    /// 1 when multi-byte pixels are big endian.
    pub is_bigendian: u8,
    /// Bytes per row.
    pub step: u32,
    /// Pixel bytes.
    #[serde(with = "byte_seq")]
    pub data: Bytes,
}

impl Sub for Image {
    fn from_owned(s: Struct) -> Result<Self, DecodeError> {
        let mut f = Fields::new(s);
        Ok(Image {
            header: f.sub("header")?,
            height: f.int("height")?,
            width: f.int("width")?,
            encoding: f.string("encoding")?,
            is_bigendian: f.int("is_bigendian")?,
            step: f.int("step")?,
            data: f.bytes("data")?,
        })
    }
    fn encode(&self, w: &mut CdrWriter) {
        self.header.encode(w);
        w.u32(self.height);
        w.u32(self.width);
        w.string(&self.encoding);
        w.u8(self.is_bigendian);
        w.u32(self.step);
        w.bytes(&self.data);
    }
}
message!(Image, "sensor_msgs/msg/Image");

/// `sensor_msgs/CompressedImage`; [`CompressedImage::decode`] decodes JPEG/PNG.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct CompressedImage {
    /// Header.
    pub header: Header,
    /// `jpeg`, `png`, or e.g. `rgb8; jpeg compressed bgr8`.
    pub format: String,
    /// The compressed bytes.
    #[serde(with = "byte_seq")]
    pub data: Bytes,
}

impl Sub for CompressedImage {
    fn from_owned(s: Struct) -> Result<Self, DecodeError> {
        let mut f = Fields::new(s);
        Ok(CompressedImage {
            header: f.sub("header")?,
            format: f.string("format")?,
            data: f.bytes("data")?,
        })
    }
    fn encode(&self, w: &mut CdrWriter) {
        self.header.encode(w);
        w.string(&self.format);
        w.bytes(&self.data);
    }
}
message!(CompressedImage, "sensor_msgs/msg/CompressedImage");

/// `sensor_msgs/RegionOfInterest`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct RegionOfInterest {
    /// Left column.
    pub x_offset: u32,
    /// Top row.
    pub y_offset: u32,
    /// Rows.
    pub height: u32,
    /// Columns.
    pub width: u32,
    /// Whether to rectify.
    pub do_rectify: bool,
}

impl Sub for RegionOfInterest {
    fn from_owned(s: Struct) -> Result<Self, DecodeError> {
        let f = Fields::new(s);
        Ok(RegionOfInterest {
            x_offset: f.int("x_offset")?,
            y_offset: f.int("y_offset")?,
            height: f.int("height")?,
            width: f.int("width")?,
            do_rectify: f.bool("do_rectify")?,
        })
    }
    fn encode(&self, w: &mut CdrWriter) {
        w.u32(self.x_offset);
        w.u32(self.y_offset);
        w.u32(self.height);
        w.u32(self.width);
        w.bool(self.do_rectify);
    }
}

/// `sensor_msgs/CameraInfo`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct CameraInfo {
    /// Header.
    pub header: Header,
    /// Image rows.
    pub height: u32,
    /// Image columns.
    pub width: u32,
    /// `plumb_bob`, `rational_polynomial`, `equidistant`, …
    pub distortion_model: String,
    /// Distortion coefficients.
    pub d: Vec<f64>,
    /// Row-major 3x3 intrinsics.
    pub k: [f64; 9],
    /// Row-major 3x3 rectification.
    pub r: [f64; 9],
    /// Row-major 3x4 projection.
    pub p: [f64; 12],
    /// Horizontal binning.
    pub binning_x: u32,
    /// Vertical binning.
    pub binning_y: u32,
    /// Region of interest.
    pub roi: RegionOfInterest,
}

impl Sub for CameraInfo {
    fn from_owned(s: Struct) -> Result<Self, DecodeError> {
        let mut f = Fields::new(s);
        // ROS 1 names (D, K, R, P) also convert.
        let pick = |f: &Fields, a: &'static str, b: &'static str| if f.has(a) { a } else { b };
        let (dn, kn, rn, pn) = (
            pick(&f, "d", "D"),
            pick(&f, "k", "K"),
            pick(&f, "r", "R"),
            pick(&f, "p", "P"),
        );
        Ok(CameraInfo {
            header: f.sub("header")?,
            height: f.int("height")?,
            width: f.int("width")?,
            distortion_model: f.string("distortion_model")?,
            d: f.f64s(dn)?,
            k: f.fixed(kn)?,
            r: f.fixed(rn)?,
            p: f.fixed(pn)?,
            binning_x: f.int("binning_x")?,
            binning_y: f.int("binning_y")?,
            roi: f.sub("roi")?,
        })
    }
    fn encode(&self, w: &mut CdrWriter) {
        self.header.encode(w);
        w.u32(self.height);
        w.u32(self.width);
        w.string(&self.distortion_model);
        w.f64s(&self.d, false);
        w.f64s(&self.k, true);
        w.f64s(&self.r, true);
        w.f64s(&self.p, true);
        w.u32(self.binning_x);
        w.u32(self.binning_y);
        self.roi.encode(w);
    }
}
message!(CameraInfo, "sensor_msgs/msg/CameraInfo");

/// `sensor_msgs/NavSatFix` (status flattened into `status`/`service`).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct NavSatFix {
    /// Header.
    pub header: Header,
    /// Fix status (-1 no fix, 0 fix, 1 SBAS, 2 GBAS).
    pub status: i8,
    /// Service bit mask (1 GPS, 2 GLONASS, 4 COMPASS, 8 GALILEO).
    pub service: u16,
    /// Latitude (deg).
    pub latitude: f64,
    /// Longitude (deg).
    pub longitude: f64,
    /// Altitude (m above the WGS84 ellipsoid).
    pub altitude: f64,
    /// Row-major 3x3 ENU position covariance (m²).
    pub position_covariance: [f64; 9],
    /// Covariance type (0 unknown … 3 known).
    pub position_covariance_type: u8,
}

impl Sub for NavSatFix {
    fn from_owned(s: Struct) -> Result<Self, DecodeError> {
        let mut f = Fields::new(s);
        let st = f.strukt("status")?;
        Ok(NavSatFix {
            header: f.sub("header")?,
            status: st.int("status")?,
            service: st.int("service")?,
            latitude: f.f64("latitude")?,
            longitude: f.f64("longitude")?,
            altitude: f.f64("altitude")?,
            position_covariance: f.fixed("position_covariance")?,
            position_covariance_type: f.int("position_covariance_type")?,
        })
    }
    fn encode(&self, w: &mut CdrWriter) {
        self.header.encode(w);
        w.i8(self.status);
        w.u16(self.service);
        w.f64(self.latitude);
        w.f64(self.longitude);
        w.f64(self.altitude);
        w.f64s(&self.position_covariance, true);
        w.u8(self.position_covariance_type);
    }
}
message!(NavSatFix, "sensor_msgs/msg/NavSatFix");

/// `sensor_msgs/Imu`.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Imu {
    /// Header.
    pub header: Header,
    /// Orientation.
    pub orientation: Quaternion,
    /// Row-major 3x3 orientation covariance.
    pub orientation_covariance: [f64; 9],
    /// Angular velocity (rad/s).
    pub angular_velocity: Vector3,
    /// Row-major 3x3 covariance.
    pub angular_velocity_covariance: [f64; 9],
    /// Linear acceleration (m/s²).
    pub linear_acceleration: Vector3,
    /// Row-major 3x3 covariance.
    pub linear_acceleration_covariance: [f64; 9],
}

impl Sub for Imu {
    fn from_owned(s: Struct) -> Result<Self, DecodeError> {
        let mut f = Fields::new(s);
        Ok(Imu {
            header: f.sub("header")?,
            orientation: f.sub("orientation")?,
            orientation_covariance: f.fixed("orientation_covariance")?,
            angular_velocity: f.sub("angular_velocity")?,
            angular_velocity_covariance: f.fixed("angular_velocity_covariance")?,
            linear_acceleration: f.sub("linear_acceleration")?,
            linear_acceleration_covariance: f.fixed("linear_acceleration_covariance")?,
        })
    }
    fn encode(&self, w: &mut CdrWriter) {
        self.header.encode(w);
        self.orientation.encode(w);
        w.f64s(&self.orientation_covariance, true);
        self.angular_velocity.encode(w);
        w.f64s(&self.angular_velocity_covariance, true);
        self.linear_acceleration.encode(w);
        w.f64s(&self.linear_acceleration_covariance, true);
    }
}
message!(Imu, "sensor_msgs/msg/Imu");

/// `std_msgs/ColorRGBA`, components 0..1.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct ColorRgba {
    /// Red.
    pub r: f32,
    /// Green.
    pub g: f32,
    /// Blue.
    pub b: f32,
    /// Alpha.
    pub a: f32,
}

impl Sub for ColorRgba {
    fn from_owned(s: Struct) -> Result<Self, DecodeError> {
        let f = Fields::new(s);
        Ok(ColorRgba {
            r: f.f32("r")?,
            g: f.f32("g")?,
            b: f.f32("b")?,
            a: f.f32("a")?,
        })
    }
    fn encode(&self, w: &mut CdrWriter) {
        for v in [self.r, self.g, self.b, self.a] {
            w.f32(v);
        }
    }
}

/// `visualization_msgs/Marker` (Humble layout; texture and mesh-file fields are written empty).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Marker {
    /// Header (frame of `pose`).
    pub header: Header,
    /// Namespace.
    pub ns: String,
    /// Id within the namespace.
    pub id: i32,
    /// Shape (see the `MARKER_*` constants).
    pub marker_type: i32,
    /// 0 add/modify, 2 delete, 3 delete all.
    pub action: i32,
    /// Pose.
    pub pose: Pose,
    /// Scale (m).
    pub scale: Vector3,
    /// Colour.
    pub color: ColorRgba,
    /// Lifetime (0 = forever).
    pub lifetime: Time,
    /// Whether to re-transform every frame.
    pub frame_locked: bool,
    /// Points for line/list types.
    pub points: Vec<Point>,
    /// Per-point colours.
    pub colors: Vec<ColorRgba>,
    /// Text for `TEXT_VIEW_FACING`.
    pub text: String,
    /// Mesh resource URI.
    pub mesh_resource: String,
}

/// Marker shape: arrow.
pub const MARKER_ARROW: i32 = 0;
/// Marker shape: cube.
pub const MARKER_CUBE: i32 = 1;
/// Marker shape: sphere.
pub const MARKER_SPHERE: i32 = 2;
/// Marker shape: cylinder.
pub const MARKER_CYLINDER: i32 = 3;
/// Marker shape: line list (pairs of points).
pub const MARKER_LINE_LIST: i32 = 5;
/// Marker shape: camera-facing text.
pub const MARKER_TEXT_VIEW_FACING: i32 = 9;
/// Marker action: delete everything in the namespace.
pub const MARKER_DELETEALL: i32 = 3;

impl Sub for Marker {
    fn from_owned(s: Struct) -> Result<Self, DecodeError> {
        let mut f = Fields::new(s);
        Ok(Marker {
            header: f.sub("header")?,
            ns: f.string("ns")?,
            id: f.int("id")?,
            marker_type: f.int("type")?,
            action: f.int("action")?,
            pose: f.sub("pose")?,
            scale: f.sub("scale")?,
            color: f.sub("color")?,
            lifetime: f.sub("lifetime")?,
            frame_locked: f.bool("frame_locked")?,
            points: f.list("points")?,
            colors: f.list("colors")?,
            text: f.string("text")?,
            mesh_resource: f.string("mesh_resource")?,
        })
    }
    fn encode(&self, w: &mut CdrWriter) {
        self.header.encode(w);
        w.string(&self.ns);
        w.i32(self.id);
        w.i32(self.marker_type);
        w.i32(self.action);
        self.pose.encode(w);
        self.scale.encode(w);
        self.color.encode(w);
        self.lifetime.encode(w);
        w.bool(self.frame_locked);
        w.count(self.points.len());
        for p in &self.points {
            p.encode(w);
        }
        w.count(self.colors.len());
        for c in &self.colors {
            c.encode(w);
        }
        w.string(""); // texture_resource
        Sub::encode(&CompressedImage::default(), w); // texture
        w.count(0); // uv_coordinates
        w.string(&self.text);
        w.string(&self.mesh_resource);
        w.string(""); // mesh_file.filename
        w.count(0); // mesh_file.data
        w.bool(false); // mesh_use_embedded_materials
    }
}
message!(Marker, "visualization_msgs/msg/Marker");

/// `visualization_msgs/MarkerArray`.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct MarkerArray {
    /// The markers.
    pub markers: Vec<Marker>,
}

impl Sub for MarkerArray {
    fn from_owned(s: Struct) -> Result<Self, DecodeError> {
        Ok(MarkerArray {
            markers: Fields::new(s).list("markers")?,
        })
    }
    fn encode(&self, w: &mut CdrWriter) {
        w.count(self.markers.len());
        for m in &self.markers {
            Sub::encode(m, w);
        }
    }
}
message!(MarkerArray, "visualization_msgs/msg/MarkerArray");
