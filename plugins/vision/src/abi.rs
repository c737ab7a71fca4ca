//! The plugin ABI's plain arrays as nalgebra types: the one place every plugin converts the
//! request's `world_from_camera` and its own poses, so that plugin code speaks nalgebra
//! (`Isometry3`, `Vector3`) like the rest of trex.

use trex_geometry::{Isometry3, Vector3, isometry_from_row_major, row_major};
use trex_plugin_api::{PluginError, Pose, Request};

/// The camera's pose in the world, checked rigid (its rotation projected onto the nearest
/// exact one). A request whose pose is not a rigid transform is bad input.
pub fn world_from_camera(request: &Request<'_>) -> Result<Isometry3<f64>, PluginError> {
    isometry_from_row_major(&request.world_from_camera)
        .map_err(|e| PluginError::bad_input(format!("world_from_camera: {e}")))
}

/// The world's up direction (+z) in the camera frame: the third row of the request's
/// rotation, normalised. Read from the matrix as given, so it never fails.
pub fn up_in_camera(request: &Request<'_>) -> Vector3<f64> {
    let m = &request.world_from_camera;
    let up = Vector3::new(m[8], m[9], m[10]);
    let norm = up.norm();
    if norm > 0.0 { up / norm } else { up }
}

/// A camera-frame pose as the ABI's representation.
pub fn pose(camera_from_object: &Isometry3<f64>) -> Pose {
    Pose {
        matrix: row_major(camera_from_object),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use trex_geometry::{Translation3, UnitQuaternion};
    use trex_plugin_api::{IDENTITY, Intrinsics};

    fn request(world_from_camera: [f64; 16]) -> Request<'static> {
        Request {
            width: 1,
            height: 1,
            rgb: [0u8; 3][..].into(),
            depth: [1.0f32][..].into(),
            intrinsics: Intrinsics {
                fx: 1.0,
                fy: 1.0,
                cx: 0.0,
                cy: 0.0,
            },
            world_from_camera,
            roi: None.into(),
            objects: Default::default(),
            instruction: "".into(),
        }
    }

    /// A camera looking straight down from 1 m: camera z = world -z, camera x = world x.
    const LOOKING_DOWN: [f64; 16] = [
        1.0, 0.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, 0.0, -1.0, 1.0, 0.0, 0.0, 0.0, 1.0,
    ];

    #[test]
    fn the_requests_pose_and_up_direction() {
        let down = request(LOOKING_DOWN);
        assert_eq!(up_in_camera(&down), Vector3::new(0.0, 0.0, -1.0));
        assert_eq!(up_in_camera(&request(IDENTITY)), Vector3::z());
        let pose = world_from_camera(&down).expect("rigid");
        let origin = pose * trex_geometry::Point3::origin();
        assert_eq!(origin, trex_geometry::Point3::new(0.0, 0.0, 1.0));
        let below = pose * trex_geometry::Point3::new(0.0, 0.0, 0.5);
        assert!((below.z - 0.5).abs() < 1e-15, "{below}");
    }

    #[test]
    fn a_request_whose_pose_is_not_rigid_is_bad_input() {
        let mut scaled = LOOKING_DOWN;
        scaled[0] = 2.0;
        let e = world_from_camera(&request(scaled)).expect_err("not rigid");
        assert_eq!(e.kind, trex_plugin_api::ErrorKind::BadInput);
        assert!(e.message.contains("world_from_camera"), "{e}");
    }

    #[test]
    fn a_pose_goes_to_the_abi_and_back() {
        let truth = Isometry3::from_parts(
            Translation3::new(0.1, -0.05, 0.6),
            UnitQuaternion::from_euler_angles(0.3, -0.2, 1.1),
        );
        let m = pose(&truth).matrix;
        assert_eq!(m[12..], [0.0, 0.0, 0.0, 1.0]);
        let back = isometry_from_row_major(&m).expect("rigid");
        assert!((back.translation.vector - truth.translation.vector).norm() < 1e-15);
        assert!(back.rotation.angle_to(&truth.rotation) < 1e-9);
    }
}
