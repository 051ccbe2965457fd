//! The IMU's mounting rotation: the physical guards judge the body frame, the sensor reports
//! its own. A leaf beside `units`: the tilt and the stability guard both turn each sample with
//! it.

use nalgebra::{Rotation3, Vector3};

/// Turns a sample from the sensor frame into the body frame (x forward, y left, z up).
///
/// Built from `tilt.imu_rotation_rpy_deg`: the sensor frame's orientation in the body frame
/// as roll, pitch, yaw in degrees, extrinsic x, then y, then z (body = Rz Ry Rx sensor). A
/// mount of (0, 0, 0) is no rotation at all, not a multiplication by the identity, so a rover
/// whose IMU is aligned decides exactly as before the mount existed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImuMount {
    body_from_sensor: Option<Rotation3<f64>>,
}

impl ImuMount {
    /// The mount of a roll, pitch and yaw in degrees (validated finite by the config).
    pub fn from_rpy_deg(rpy_deg: [f64; 3]) -> ImuMount {
        let [roll, pitch, yaw] = rpy_deg.map(f64::to_radians);
        ImuMount {
            body_from_sensor: (rpy_deg != [0.0; 3])
                .then(|| Rotation3::from_euler_angles(roll, pitch, yaw)),
        }
    }

    /// One vector of a sample (specific force or rates), sensor frame, in the body frame.
    /// A non-finite component stays non-finite, so the guards' finiteness checks still see it.
    ///
    /// # Real-time
    /// Does not allocate, lock or block: at most one 3 x 3 product.
    pub fn to_body(&self, sensor: [f32; 3]) -> Vector3<f64> {
        let v = Vector3::from(sensor.map(f64::from));
        match &self.body_from_sensor {
            Some(r) => r * v,
            None => v,
        }
    }

    /// The inverse: a body-frame vector as the mounted sensor reads it (the simulator's IMU).
    pub fn to_sensor(&self, body: [f64; 3]) -> [f64; 3] {
        match &self.body_from_sensor {
            Some(r) => (r.inverse() * Vector3::from(body)).into(),
            None => body,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_aligned_mount_passes_the_sample_bit_for_bit() {
        let m = ImuMount::from_rpy_deg([0.0; 3]);
        let v = [0.1f32, -9.8, 1.0e-7];
        assert_eq!(m.to_body(v), Vector3::from(v.map(f64::from)));
    }

    #[test]
    fn a_sensor_turned_a_quarter_about_z_reads_forward_as_its_minus_y() {
        // Sensor x points left (yaw +90 deg): the body's forward is the sensor's -y.
        let m = ImuMount::from_rpy_deg([0.0, 0.0, 90.0]);
        let body = m.to_body([0.0, -1.0, 0.0]);
        assert!(
            (body - Vector3::new(1.0, 0.0, 0.0)).norm() < 1e-12,
            "{body}"
        );
        // Upside down (roll 180 deg): gravity's reaction reads -z in the sensor, +z in the body.
        let flipped = ImuMount::from_rpy_deg([180.0, 0.0, 0.0]);
        let up = flipped.to_body([0.0, 0.0, -9.81]);
        assert!((up - Vector3::new(0.0, 0.0, 9.81)).norm() < 1e-5, "{up}");
    }

    #[test]
    fn to_sensor_undoes_to_body() {
        let m = ImuMount::from_rpy_deg([15.0, -40.0, 120.0]);
        let body = [0.3, -2.0, 9.7];
        let back = m.to_body(m.to_sensor(body).map(|x| x as f32));
        assert!((back - Vector3::from(body)).norm() < 1e-5, "{back}");
        assert_eq!(ImuMount::from_rpy_deg([0.0; 3]).to_sensor(body), body);
    }

    #[test]
    fn a_non_finite_component_stays_non_finite() {
        let m = ImuMount::from_rpy_deg([10.0, 20.0, 30.0]);
        assert!(
            m.to_body([f32::NAN, 0.0, 0.0])
                .iter()
                .any(|x| !x.is_finite())
        );
        assert!(
            m.to_body([0.0, f32::INFINITY, 0.0])
                .iter()
                .any(|x| !x.is_finite())
        );
    }
}
