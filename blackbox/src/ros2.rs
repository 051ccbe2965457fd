//! The IMU as ROS 2 sees it (issue 35): every sample also as `sensor_msgs/msg/Imu`, CDR-encoded
//! with its `ros2msg` schema, on [`ROS_IMU_TOPIC`], so `ros2 bag` tools, Foxglove's ROS panels
//! and any ROS 2 MCAP reader take the black box's IMU as their own.
//!
//! The message: `header.stamp` is the sample's sensor stamp in wall-clock time (the file's
//! clock anchor), `header.frame_id` is [`IMU_FRAME_ID`]; the orientation is not estimated, so
//! `orientation_covariance[0]` is -1 (REP 145); angular velocity (rad/s) and linear
//! acceleration (m/s^2, specific force) are the sample's, in its body frame (x forward, y
//! left, z up: REP 103), with covariances 0 (not known).

use tipguard_wire::ImuSample;

/// The ROS 2 IMU channel's topic.
pub const ROS_IMU_TOPIC: &str = "/tipguard/imu/data";
/// The schema's name.
pub const IMU_SCHEMA_NAME: &str = "sensor_msgs/msg/Imu";
/// `header.frame_id` of every message.
pub const IMU_FRAME_ID: &str = "imu_link";

/// `sensor_msgs/msg/Imu` with the types it uses, as ROS 2's MCAP writer concatenates them
/// (`ros2msg` schema encoding).
pub const IMU_MSG_DEFINITION: &str = "\
std_msgs/Header header
geometry_msgs/Quaternion orientation
float64[9] orientation_covariance
geometry_msgs/Vector3 angular_velocity
float64[9] angular_velocity_covariance
geometry_msgs/Vector3 linear_acceleration
float64[9] linear_acceleration_covariance
================================================================================
MSG: std_msgs/Header
builtin_interfaces/Time stamp
string frame_id
================================================================================
MSG: builtin_interfaces/Time
int32 sec
uint32 nanosec
================================================================================
MSG: geometry_msgs/Quaternion
float64 x 0
float64 y 0
float64 z 0
float64 w 1
================================================================================
MSG: geometry_msgs/Vector3
float64 x
float64 y
float64 z
";

/// Little-endian CDR with the XCDR1 encapsulation header; alignment counts from after it.
struct Cdr {
    bytes: Vec<u8>,
}

impl Cdr {
    fn new() -> Cdr {
        Cdr {
            bytes: vec![0x00, 0x01, 0x00, 0x00],
        }
    }

    fn align(&mut self, to: usize) {
        while !(self.bytes.len() - 4).is_multiple_of(to) {
            self.bytes.push(0);
        }
    }

    fn u32(&mut self, v: u32) {
        self.align(4);
        self.bytes.extend_from_slice(&v.to_le_bytes());
    }

    fn i32(&mut self, v: i32) {
        self.align(4);
        self.bytes.extend_from_slice(&v.to_le_bytes());
    }

    fn f64s(&mut self, values: &[f64]) {
        self.align(8);
        for v in values {
            self.bytes.extend_from_slice(&v.to_le_bytes());
        }
    }

    fn string(&mut self, s: &str) {
        self.u32(u32::try_from(s.len() + 1).unwrap_or(u32::MAX));
        self.bytes.extend_from_slice(s.as_bytes());
        self.bytes.push(0);
    }
}

/// `sample` as a CDR-encoded `sensor_msgs/msg/Imu` stamped `stamp_wall_ns` (ns since the Unix
/// epoch).
pub fn imu_cdr(sample: &ImuSample, stamp_wall_ns: u64) -> Vec<u8> {
    let mut cdr = Cdr::new();
    let sec = i32::try_from(stamp_wall_ns / 1_000_000_000).unwrap_or(i32::MAX);
    cdr.i32(sec);
    cdr.u32((stamp_wall_ns % 1_000_000_000) as u32);
    cdr.string(IMU_FRAME_ID);
    cdr.f64s(&[0.0, 0.0, 0.0, 1.0]);
    let mut unknown = [0.0; 9];
    unknown[0] = -1.0;
    cdr.f64s(&unknown);
    let [ax, ay, az] = sample.accel_mps2().map(f64::from);
    let [gx, gy, gz] = sample.gyro_radps().map(f64::from);
    cdr.f64s(&[gx, gy, gz]);
    cdr.f64s(&[0.0; 9]);
    cdr.f64s(&[ax, ay, az]);
    cdr.f64s(&[0.0; 9]);
    cdr.bytes
}

/// A CDR reader over one message, with the alignment [`imu_cdr`] writes.
struct CdrReader<'a> {
    bytes: &'a [u8],
    at: usize,
}

impl CdrReader<'_> {
    fn take(&mut self, align: usize, n: usize) -> Result<&[u8], String> {
        while !(self.at - 4).is_multiple_of(align) {
            self.at += 1;
        }
        let field = self
            .bytes
            .get(self.at..self.at + n)
            .ok_or_else(|| format!("ends at byte {} of {} bytes", self.at, self.bytes.len()))?;
        self.at += n;
        Ok(field)
    }

    fn u32(&mut self) -> Result<u32, String> {
        Ok(u32::from_le_bytes(
            self.take(4, 4)?.try_into().unwrap_or_default(),
        ))
    }

    fn f64s<const N: usize>(&mut self) -> Result<[f64; N], String> {
        let mut out = [0.0; N];
        for v in &mut out {
            *v = f64::from_le_bytes(self.take(8, 8)?.try_into().unwrap_or_default());
        }
        Ok(out)
    }
}

/// A CDR-encoded `sensor_msgs/msg/Imu` (any ROS 2 writer's): its header stamp (ns since the
/// epoch of the writer's clock) and the sample's values in tipguard's axis order (ax, ay, az,
/// gx, gy, gz), rounded to `f32`.
///
/// # Errors
/// What is wrong with the bytes: another encapsulation (big-endian CDR, XCDR2), too short, a
/// negative stamp, a frame id that is not a string.
pub fn imu_from_cdr(data: &[u8]) -> Result<(u64, [f32; 6]), String> {
    match data.get(..2) {
        Some([0x00, 0x01]) => {}
        Some(other) => {
            return Err(format!(
                "encapsulation {other:02x?}: only little-endian CDR (00 01) is read"
            ));
        }
        None => return Err("shorter than its encapsulation header".to_owned()),
    }
    let mut r = CdrReader { bytes: data, at: 4 };
    let sec = r.u32()? as i32;
    let nanosec = r.u32()?;
    if sec < 0 || nanosec >= 1_000_000_000 {
        return Err(format!("header stamp {sec} s {nanosec} ns is not a time"));
    }
    let frame_len = r.u32()? as usize;
    let frame = r.take(1, frame_len)?;
    if frame.last() != Some(&0) {
        return Err("header.frame_id is not a NUL-terminated string".to_owned());
    }
    let _orientation: [f64; 4] = r.f64s()?;
    let _orientation_covariance: [f64; 9] = r.f64s()?;
    let [gx, gy, gz] = r.f64s::<3>()?;
    let _gyro_covariance: [f64; 9] = r.f64s()?;
    let [ax, ay, az] = r.f64s::<3>()?;
    let _accel_covariance: [f64; 9] = r.f64s()?;
    let stamp_ns = u64::try_from(sec).unwrap_or(0) * 1_000_000_000 + u64::from(nanosec);
    Ok((stamp_ns, [ax, ay, az, gx, gy, gz].map(|v| v as f32)))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_cdr_layout_has_every_field_at_its_aligned_offset() {
        let sample = ImuSample::new(1, 2, [1.0, 2.0, 9.5], [0.25, 0.5, 0.75]);
        let bytes = imu_cdr(&sample, 1_766_534_400_123_456_789);
        // Header 4; sec 4, nanosec 4, frame_id 4 + 9 ("imu_link" and NUL) = 21, aligned to 24;
        // then 4 + 9 + 3 + 9 + 3 + 9 doubles.
        assert_eq!(bytes.len(), 4 + 24 + 37 * 8);
        assert_eq!(&bytes[..4], &[0, 1, 0, 0]);
        assert_eq!(&bytes[4..8], &1_766_534_400i32.to_le_bytes());
        assert_eq!(&bytes[8..12], &123_456_789u32.to_le_bytes());
        let f = |i: usize| f64::from_le_bytes(bytes[28 + 8 * i..36 + 8 * i].try_into().unwrap());
        assert_eq!(f(3), 1.0, "w");
        assert_eq!(f(4), -1.0, "orientation unknown");
        assert_eq!([f(13), f(14), f(15)], [0.25, 0.5, 0.75]);
        assert_eq!([f(25), f(26), f(27)], [1.0, 2.0, 9.5]);
        assert_eq!(
            imu_from_cdr(&bytes),
            Ok((1_766_534_400_123_456_789, [1.0, 2.0, 9.5, 0.25, 0.5, 0.75]))
        );
        for cut in [0, 3, 20, bytes.len() - 1] {
            assert!(imu_from_cdr(&bytes[..cut]).is_err(), "cut at {cut}");
        }
        let mut big_endian = bytes.clone();
        big_endian[1] = 0x00;
        assert!(
            imu_from_cdr(&big_endian)
                .unwrap_err()
                .contains("little-endian")
        );
    }
}
