//! Camera poses, the relative pose and the error metrics, in f64, in the Cambridge / NVM
//! convention: a pose is the camera centre `c` (world, metres) and the w-first unit
//! quaternion `q` of the world-to-camera rotation `R`, so a world point X maps to camera
//! coordinates by `R (X - c)` and `t = -R c`.
//!
//! The relative pose is expressed in camera 2's frame (OpenCV): `x2 = R12 x1 + T12` with
//! `R12 = q2 * conj(q1)` and `T12 = R2 (c1 - c2)`.

use glam::{DMat3, DQuat, DVec3};

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose {
    /// Camera centre in world coordinates.
    pub centre: DVec3,
    /// World-to-camera rotation, unit quaternion.
    pub rotation: DQuat,
}

/// A quaternion from its w-first components (the dataset's `W P Q R`).
pub fn quat_wxyz(w: f64, x: f64, y: f64, z: f64) -> DQuat {
    DQuat::from_xyzw(x, y, z, w)
}

/// The same rotation with w >= 0 (q and -q are one rotation): the form labels and
/// printed results use, so components compare.
pub fn w_positive(q: DQuat) -> DQuat {
    if q.w < 0.0 {
        -q
    } else {
        q
    }
}

/// The w-first components of a quaternion.
pub fn wxyz(q: DQuat) -> [f64; 4] {
    [q.w, q.x, q.y, q.z]
}

impl Pose {
    pub fn new(centre: DVec3, rotation: DQuat) -> Pose {
        Pose { centre, rotation }
    }

    /// The world-to-camera rotation matrix.
    pub fn rotation_matrix(&self) -> DMat3 {
        DMat3::from_quat(self.rotation)
    }

    /// The translation `t = -R c` of `x_cam = R X + t`.
    pub fn translation(&self) -> DVec3 {
        -(self.rotation_matrix() * self.centre)
    }

    /// Camera coordinates of a world point.
    pub fn to_camera(&self, world: DVec3) -> DVec3 {
        self.rotation_matrix() * (world - self.centre)
    }

    /// The camera's viewing direction (+z of the camera) in world coordinates.
    pub fn forward(&self) -> DVec3 {
        self.rotation_matrix().transpose() * DVec3::Z
    }

    /// The pose that sees the world mirrored in its x = 0 plane as this pose's image flipped
    /// left to right. With M = S = diag(-1, 1, 1): c' = M c and R' = S R M, a proper rotation
    /// (quaternion (w, x, -y, -z)); a point X seen at camera coordinates (u, v, w) appears at
    /// M X as (-u, v, w). Relative poses follow: T12' = S T12 and R12' = S R12 S, so a flipped
    /// pair is a new, consistent training pair.
    pub fn mirrored(&self) -> Pose {
        let q = self.rotation;
        Pose { centre: DVec3::new(-self.centre.x, self.centre.y, self.centre.z), rotation: DQuat::from_xyzw(q.x, -q.y, -q.z, q.w) }
    }

    /// The camera that looks through a crop of this camera's image whose centre sits `dx`
    /// pixels right of and `dy` pixels below the principal point (`focal` in the same
    /// pixels): the same centre, turned so its optical axis is the ray through the crop's
    /// centre (yaw about its y axis, then pitch about the new x axis). The crop is that
    /// camera's image up to a small homography, so a random crop is a rotated view.
    pub fn looking_through_crop(&self, dx: f64, dy: f64, focal: f64) -> Pose {
        Pose { centre: self.centre, rotation: crop_turn(dx, dy, focal) * self.rotation }
    }
}

/// The turn from a camera to the one looking through a crop of its image (see
/// `Pose::looking_through_crop`): that camera's rotation is this times the frame's.
pub fn crop_turn(dx: f64, dy: f64, focal: f64) -> DQuat {
    let yaw = DQuat::from_rotation_y(-dx.atan2(focal));
    let pitch = DQuat::from_rotation_x(dy.atan2(dx.hypot(focal)));
    pitch * yaw
}

/// The relative pose of two frames' cameras from the one between the cameras that look
/// through crops of them (`turn_1`, `turn_2`: their `crop_turn`s), which is what a network
/// trained on crop-turned labels predicts: with R_i' = turn_i R_i, q12' = turn_2 q12
/// turn_1^-1 and T12' = turn_2 T12.
pub fn relative_pose_of_frames(t12_crops: DVec3, q12_crops: DQuat, turn_1: DQuat, turn_2: DQuat) -> (DVec3, DQuat) {
    let back = turn_2.conjugate();
    (back * t12_crops, back * q12_crops * turn_1)
}

/// The pose of camera 2 relative to camera 1, in camera 2's frame: (T12, q12).
pub fn relative_pose(p1: &Pose, p2: &Pose) -> (DVec3, DQuat) {
    let q12 = p2.rotation * p1.rotation.conjugate();
    let t12 = p2.rotation_matrix() * (p1.centre - p2.centre);
    (t12, q12)
}

/// ||T_hat - T|| in metres.
pub fn translation_error(t_hat: DVec3, t: DVec3) -> f64 {
    (t_hat - t).length()
}

/// 2 acos(|<q_hat, q>|) in degrees, both normalised first (un-normalised predictions are
/// allowed; a zero quaternion gives 180).
pub fn rotation_error_deg(q_hat: DQuat, q: DQuat) -> f64 {
    let (a, b) = (q_hat.length(), q.length());
    if a == 0.0 || b == 0.0 {
        return 180.0;
    }
    let d = (q_hat.dot(q) / (a * b)).abs().clamp(-1.0, 1.0);
    2.0 * d.acos().to_degrees()
}

/// The angle between two translation directions in degrees (180 when either is zero: a
/// zero vector has no direction to be right about).
pub fn direction_error_deg(t_hat: DVec3, t: DVec3) -> f64 {
    let (a, b) = (t_hat.length(), t.length());
    if a == 0.0 || b == 0.0 {
        return 180.0;
    }
    (t_hat.dot(t) / (a * b)).clamp(-1.0, 1.0).acos().to_degrees()
}

/// The rotation angle of a quaternion in degrees (its distance from the identity).
pub fn rotation_angle_deg(q: DQuat) -> f64 {
    rotation_error_deg(q, DQuat::IDENTITY)
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    fn yaw(deg: f64) -> DQuat {
        DQuat::from_rotation_z(deg.to_radians())
    }

    #[test]
    fn pure_translation_is_the_centre_offset_seen_from_camera_2() {
        let p1 = Pose::new(DVec3::new(1.0, 2.0, 3.0), DQuat::IDENTITY);
        let p2 = Pose::new(DVec3::new(4.0, 2.0, 3.0), DQuat::IDENTITY);
        let (t, q) = relative_pose(&p1, &p2);
        assert_relative_eq!(t, DVec3::new(-3.0, 0.0, 0.0), epsilon = 1e-12);
        assert_relative_eq!(rotation_angle_deg(q), 0.0, epsilon = 1e-6);
    }

    #[test]
    fn pure_rotation_has_zero_translation_and_the_angle_between() {
        let c = DVec3::new(5.0, -1.0, 2.0);
        let (t, q) = relative_pose(&Pose::new(c, yaw(10.0)), &Pose::new(c, yaw(35.0)));
        assert_relative_eq!(t.length(), 0.0, epsilon = 1e-12);
        assert_relative_eq!(rotation_angle_deg(q), 25.0, epsilon = 1e-9);
    }

    #[test]
    fn a_mirrored_pose_sees_the_mirrored_world_flipped_left_to_right() {
        let pose = Pose::new(DVec3::new(1.5, -2.0, 0.7), DQuat::from_euler(glam::EulerRot::XYZ, 0.3, -0.8, 1.1));
        let mirror = pose.mirrored();
        assert_relative_eq!(mirror.rotation_matrix().determinant(), 1.0, epsilon = 1e-12);
        for x in [DVec3::new(3.0, 1.0, 8.0), DVec3::new(-4.0, 2.5, -6.0)] {
            let seen = pose.to_camera(x);
            let seen_mirrored = mirror.to_camera(DVec3::new(-x.x, x.y, x.z));
            assert_relative_eq!(seen_mirrored, DVec3::new(-seen.x, seen.y, seen.z), epsilon = 1e-12);
        }
    }

    #[test]
    fn mirroring_a_pair_mirrors_its_relative_pose() {
        let p1 = Pose::new(DVec3::new(1.0, 0.2, -3.0), DQuat::from_euler(glam::EulerRot::YXZ, 0.4, 0.1, -0.2));
        let p2 = Pose::new(DVec3::new(-0.5, 0.4, 2.0), DQuat::from_euler(glam::EulerRot::YXZ, -0.3, 0.05, 0.15));
        let (t, q) = relative_pose(&p1, &p2);
        let (tm, qm) = relative_pose(&p1.mirrored(), &p2.mirrored());
        let s = DMat3::from_diagonal(DVec3::new(-1.0, 1.0, 1.0));
        assert_relative_eq!(tm, s * t, epsilon = 1e-12);
        let (rm, r) = (DMat3::from_quat(qm), DMat3::from_quat(q));
        assert_relative_eq!(rm, s * r * s, epsilon = 1e-12);
        // The angle is kept and the translation's length: a flip changes neither error floor.
        assert_relative_eq!(rotation_angle_deg(qm), rotation_angle_deg(q), epsilon = 1e-9);
    }

    #[test]
    fn the_relative_pose_maps_camera_1_coordinates_to_camera_2() {
        let p1 = Pose::new(DVec3::new(0.3, -2.0, 1.5), quat_wxyz(0.7, 0.1, -0.5, 0.2).normalize());
        let p2 = Pose::new(DVec3::new(-1.0, 4.0, 1.7), quat_wxyz(0.2, 0.9, 0.1, -0.3).normalize());
        let (t, q) = relative_pose(&p1, &p2);
        for x in [DVec3::new(1.0, 2.0, 3.0), DVec3::new(-7.0, 0.5, 10.0)] {
            let x1 = p1.to_camera(x);
            let x2 = p2.to_camera(x);
            assert_relative_eq!(DMat3::from_quat(q) * x1 + t, x2, epsilon = 1e-9);
        }
        // Order reversed gives the inverse: x1 = R21 x2 + T21 with R21 = R12^T, T21 = -R12^T T12.
        let (t21, q21) = relative_pose(&p2, &p1);
        assert_relative_eq!(rotation_error_deg(q21, q.conjugate()), 0.0, epsilon = 1e-6);
        assert_relative_eq!(t21, -(DMat3::from_quat(q).transpose() * t), epsilon = 1e-9);
    }

    #[test]
    fn metrics_on_known_cases() {
        assert_relative_eq!(translation_error(DVec3::new(1.0, 2.0, 2.0), DVec3::ZERO), 3.0);
        assert_relative_eq!(rotation_error_deg(yaw(30.0), yaw(-15.0)), 45.0, epsilon = 1e-9);
        // q and -q are the same rotation; scale does not matter.
        assert_relative_eq!(rotation_error_deg(-yaw(20.0) * 3.0, yaw(20.0)), 0.0, epsilon = 1e-6);
        assert_relative_eq!(direction_error_deg(DVec3::X, DVec3::Y * 5.0), 90.0, epsilon = 1e-9);
        assert_eq!(direction_error_deg(DVec3::ZERO, DVec3::X), 180.0);
    }

    #[test]
    fn a_crop_is_seen_by_a_camera_turned_to_its_centre() {
        let p = Pose::new(DVec3::new(1.0, -2.0, 0.5), quat_wxyz(0.7, 0.1, -0.5, 0.2).normalize());
        let focal = 112.6;
        for (dx, dy) in [(0.0, 0.0), (33.0, 0.0), (-20.0, 4.5), (10.0, -4.0)] {
            let v = p.looking_through_crop(dx, dy, focal);
            // The world point on the ray through the crop's centre lies on the new optical axis.
            let ray = p.rotation_matrix().transpose() * DVec3::new(dx, dy, focal);
            let seen = v.to_camera(p.centre + 7.0 * ray);
            assert!(seen.x.abs() < 1e-9 && seen.y.abs() < 1e-9 && seen.z > 0.0, "({dx}, {dy}): {seen}");
            // A point right of the crop's centre in the image stays right of it, one below stays below.
            let right = v.to_camera(p.centre + p.rotation_matrix().transpose() * DVec3::new(dx + 5.0, dy, focal));
            let below = v.to_camera(p.centre + p.rotation_matrix().transpose() * DVec3::new(dx, dy + 5.0, focal));
            assert!(right.x > 0.0 && right.y.abs() < 0.05 * right.x && below.y > 0.0, "({dx}, {dy}): {right} {below}");
            assert_eq!(v.centre, p.centre);
            assert!((v.rotation.length() - 1.0).abs() < 1e-12);
        }
        let turned = p.looking_through_crop(33.0, 0.0, focal);
        assert!((rotation_error_deg(turned.rotation, p.rotation) - (33.0f64 / focal).atan().to_degrees()).abs() < 1e-9);
    }

    #[test]
    fn the_relative_pose_between_crops_turns_back_to_the_frames_one() {
        let p1 = Pose::new(DVec3::new(1.0, -2.0, 0.5), quat_wxyz(0.7, 0.1, -0.5, 0.2).normalize());
        let p2 = Pose::new(DVec3::new(-0.5, 0.3, 2.0), quat_wxyz(0.2, 0.9, 0.1, -0.3).normalize());
        let (t12, q12) = relative_pose(&p1, &p2);
        for ((dx1, dy1), (dx2, dy2)) in [((0.0, 0.0), (0.0, 0.0)), ((33.0, 0.0), (-20.0, 4.5)), ((-12.0, -7.0), (25.0, 9.0))] {
            let (turn_1, turn_2) = (crop_turn(dx1, dy1, 112.6), crop_turn(dx2, dy2, 98.0));
            let (c1, c2) = (p1.looking_through_crop(dx1, dy1, 112.6), p2.looking_through_crop(dx2, dy2, 98.0));
            let (t_crops, q_crops) = relative_pose(&c1, &c2);
            let (t, q) = relative_pose_of_frames(t_crops, q_crops, turn_1, turn_2);
            assert!((t - t12).length() < 1e-12 && rotation_error_deg(q, q12) < 1e-9, "{t} {t12} {q} {q12}");
            // Off-centre crops do change the pose between them (the undo is not a no-op).
            if dx1 != 0.0 {
                assert!(rotation_error_deg(q_crops, q12) > 1.0 && (t_crops - t12).length() > 1e-3);
            }
        }
    }

}
