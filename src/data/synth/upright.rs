//! The world frame a render along someone's pose files is built in: found from the cameras
//! themselves, so a reconstruction with any up axis (COLMAP's and two of the Cambridge
//! scenes' are not z-up) gives an upright street, and the same trajectories turned or moved
//! in their world give the same frames.
//!
//! Hand-held footage is held roughly upright: each camera's image "down" axis (+y of the
//! OpenCV camera) points roughly along gravity, so their mean is the world's down. The
//! horizontal axes follow the cameras too (where they mostly look, else the long axis of
//! where they stand), and the origin is the mean camera centre: every choice is
//! equivariant, so a rigid motion of the input leaves the canonical poses unchanged.

use crate::geometry::Pose;
use glam::{DMat3, DQuat, DVec3};

/// How well the cameras' down axes must agree (the length of their mean, 1 when all
/// agree): below it no up direction stands out. Upright hand-held footage gives 0.95-0.99
/// (ShopFacade 0.98); cameras rolled at random give about 0.
pub const MIN_AGREEMENT: f64 = 0.5;

/// Where the mean horizontal viewing direction is at least this long, it sets the
/// canonical x axis (cameras mostly look one way, at a facade); else the long axis of the
/// camera centres does.
const LOOK_AXIS_AGREEMENT: f64 = 0.25;

/// A rigid map from the pose file's world to the canonical one: x' = rotation (x - origin).
#[derive(Debug, Clone, Copy)]
pub struct WorldFrame {
    pub rotation: DMat3,
    pub origin: DVec3,
    /// The up direction found, in the pose file's world.
    pub up: DVec3,
    /// The length of the mean of the cameras' down axes (`MIN_AGREEMENT`).
    pub agreement: f64,
}

impl WorldFrame {
    /// The frame of `poses`, or why no up direction stands out.
    pub fn of_cameras(poses: &[Pose]) -> Result<WorldFrame, String> {
        let finite: Vec<&Pose> = poses.iter().filter(|p| p.centre.is_finite() && p.rotation.is_finite()).collect();
        if finite.is_empty() {
            return Err("no camera to find the world's up direction from".into());
        }
        let n = finite.len() as f64;
        // The world direction of each camera's image y axis: the second row of R.
        let down = finite.iter().map(|p| p.rotation_matrix().transpose() * DVec3::Y).sum::<DVec3>() / n;
        let agreement = down.length();
        if agreement < MIN_AGREEMENT {
            return Err(format!(
                "no up direction stands out: the cameras' image-down axes average to a vector of length {agreement:.2} \
                 ({MIN_AGREEMENT} needed; upright hand-held footage gives about 0.95), so the trajectories are not \
                 of cameras held upright"
            ));
        }
        let up = -down / agreement;
        let origin = finite.iter().map(|p| p.centre).sum::<DVec3>() / n;
        let horizontal = |v: DVec3| v - up * v.dot(up);
        let look = finite.iter().map(|p| horizontal(p.forward())).sum::<DVec3>() / n;
        let x = if look.length() >= LOOK_AXIS_AGREEMENT { look.normalize() } else { long_axis(&finite, origin, up) };
        let y = up.cross(x);
        // Rows x, y, up: the map into the canonical axes.
        let rotation = DMat3::from_cols(x, y, up).transpose();
        Ok(WorldFrame { rotation, origin, up, agreement })
    }

    /// A camera of the pose file's world in the canonical one (x_cam = R X + t is kept:
    /// R' = R rotation^T, c' = rotation (c - origin)).
    pub fn to_canonical(&self, p: &Pose) -> Pose {
        let turn = DQuat::from_mat3(&self.rotation.transpose());
        Pose::new(self.rotation * (p.centre - self.origin), (p.rotation * turn).normalize())
    }

    /// A point of the canonical world in the pose file's.
    pub fn point_from_canonical(&self, x: DVec3) -> DVec3 {
        self.rotation.transpose() * x + self.origin
    }

    /// The pose file's axis nearest the up direction ("+z", "-y", ...) and the angle from
    /// it in degrees.
    pub fn nearest_axis(&self) -> (&'static str, f64) {
        let axes = [("+x", DVec3::X), ("-x", -DVec3::X), ("+y", DVec3::Y), ("-y", -DVec3::Y), ("+z", DVec3::Z), ("-z", -DVec3::Z)];
        let (name, axis) = axes.iter().copied().max_by(|a, b| a.1.dot(self.up).total_cmp(&b.1.dot(self.up))).expect("six axes");
        (name, axis.dot(self.up).clamp(-1.0, 1.0).acos().to_degrees())
    }
}

/// The horizontal direction along which the camera centres spread most (the principal
/// axis of their horizontal scatter), its sign set by the scatter's skew so that it does
/// not depend on the input's axes.
fn long_axis(poses: &[&Pose], origin: DVec3, up: DVec3) -> DVec3 {
    // Any horizontal basis (a, b); the 2x2 scatter in it; its top eigenvector.
    let a = up.any_orthonormal_vector();
    let b = up.cross(a);
    let (mut saa, mut sab, mut sbb) = (0.0, 0.0, 0.0);
    for p in poses {
        let d = p.centre - origin;
        let (u, v) = (d.dot(a), d.dot(b));
        saa += u * u;
        sab += u * v;
        sbb += v * v;
    }
    let angle = 0.5 * (2.0 * sab).atan2(saa - sbb);
    let axis = a * angle.cos() + b * angle.sin();
    let skew: f64 = poses.iter().map(|p| (p.centre - origin).dot(axis).powi(3)).sum();
    if skew < 0.0 {
        -axis
    } else {
        axis
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::data::synth::look;

    fn street() -> Vec<Pose> {
        // A walk along +x looking at +y (the look axis), and one looking both ways (no
        // look axis: the long axis decides).
        (0..20).map(|i| look(DVec3::new(i as f64 * 0.7, 0.3 * (i as f64).sin(), 1.6), 1.5 + 0.1 * (i as f64 * 0.5).cos(), 0.02)).collect()
    }

    fn moved(poses: &[Pose], turn: DQuat, shift: DVec3) -> Vec<Pose> {
        let m = DMat3::from_quat(turn);
        // The world turned: X' = M X + shift; a camera's R' = R M^T.
        poses.iter().map(|p| Pose::new(m * p.centre + shift, (p.rotation * turn.inverse()).normalize())).collect()
    }

    fn same(a: &[Pose], b: &[Pose]) {
        for (p, q) in a.iter().zip(b) {
            assert!((p.centre - q.centre).length() < 1e-9, "{p:?} {q:?}");
            assert!(p.rotation.dot(q.rotation).abs() > 1.0 - 1e-12, "{p:?} {q:?}");
        }
    }

    /// Turning and moving the input's world leaves the canonical cameras as they were,
    /// for a facade's cameras (look axis) and for cameras looking every way (long axis).
    #[test]
    fn the_canonical_cameras_ignore_how_the_world_was_placed() {
        let facade = street();
        let mut both_ways = facade.clone();
        both_ways.extend((0..20).map(|i| look(DVec3::new(i as f64 * 0.7 + 3.0, 4.0, 1.6), -1.5, 0.0)));
        for poses in [facade, both_ways] {
            let base = WorldFrame::of_cameras(&poses).unwrap();
            let canonical: Vec<Pose> = poses.iter().map(|p| base.to_canonical(p)).collect();
            for (axis, angle, shift) in [(DVec3::X, 3.0, DVec3::new(5.0, -2.0, 100.0)), (DVec3::new(1.0, 2.0, -0.5), 1.1, DVec3::ZERO), (DVec3::Z, 0.7, DVec3::new(-40.0, 7.0, 0.0))] {
                let turn = DQuat::from_axis_angle(axis.normalize(), angle);
                let other = moved(&poses, turn, shift);
                let frame = WorldFrame::of_cameras(&other).unwrap();
                assert!((frame.up - DMat3::from_quat(turn) * base.up).length() < 1e-9);
                same(&canonical, &other.iter().map(|p| frame.to_canonical(p)).collect::<Vec<_>>());
            }
        }
    }

    /// Upright cameras come out upright: the canonical up is +z, the input's own +z here,
    /// and x_cam = R X + t holds for a point carried into the canonical world.
    #[test]
    fn upright_cameras_keep_z_up_and_their_views() {
        let poses = street();
        let frame = WorldFrame::of_cameras(&poses).unwrap();
        assert_eq!(frame.nearest_axis().0, "+z");
        assert!(frame.nearest_axis().1 < 2.0, "{:?}", frame.nearest_axis());
        assert!(frame.agreement > 0.99);
        let x = DVec3::new(3.0, 5.0, 2.0);
        let canonical_x = frame.rotation * (x - frame.origin);
        assert!((frame.point_from_canonical(canonical_x) - x).length() < 1e-12);
        for p in &poses {
            assert!((p.to_camera(x) - frame.to_canonical(p).to_camera(canonical_x)).length() < 1e-9);
            let c = frame.to_canonical(p);
            // Image down points down in the canonical world.
            assert!((c.rotation_matrix().transpose() * DVec3::Y).z < -0.9);
        }
    }

    /// A world whose up is -y (as some reconstructions have) is found to be so, and
    /// cameras rolled every which way are refused.
    #[test]
    fn another_up_axis_is_found_and_no_up_is_refused() {
        let turn = DQuat::from_rotation_x(std::f64::consts::FRAC_PI_2);
        let poses = moved(&street(), turn, DVec3::ZERO);
        let frame = WorldFrame::of_cameras(&poses).unwrap();
        assert_eq!(frame.nearest_axis().0, "-y", "{:?}", frame.up);
        let rolled: Vec<Pose> = street().iter().enumerate().map(|(i, p)| Pose::new(p.centre, (DQuat::from_rotation_z(i as f64 * 2.4) * p.rotation).normalize())).collect();
        let err = WorldFrame::of_cameras(&rolled).unwrap_err();
        assert!(err.contains("no up direction stands out"), "{err}");
    }
}
