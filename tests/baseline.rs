//! The classical baseline: the 5-point solver, RANSAC and pose recovery on synthetic
//! correspondences.

use glam::{DMat3, DQuat, DVec3};
use rpnet_gpu::baseline::five_point::{essential_from_pose, five_point};
use rpnet_gpu::baseline::ransac::{find_essential, recover_pose, RansacConfig};
use rpnet_gpu::rng::Rng;

fn random_unit(rng: &mut Rng) -> DVec3 {
    loop {
        let v = DVec3::new(rng.unit() * 2.0 - 1.0, rng.unit() * 2.0 - 1.0, rng.unit() * 2.0 - 1.0);
        if v.length() > 0.1 && v.length() <= 1.0 {
            return v.normalize();
        }
    }
}

/// A relative pose with up to 30 degrees of rotation and a unit translation, and `n` points
/// in front of both cameras, as normalised image points (x1, x2).
fn scene(rng: &mut Rng, n: usize) -> (DMat3, DVec3, Vec<DVec3>, Vec<DVec3>) {
    let r = DMat3::from_quat(DQuat::from_axis_angle(random_unit(rng), (rng.unit() * 30.0).to_radians()));
    let t = random_unit(rng);
    let (mut x1, mut x2) = (Vec::new(), Vec::new());
    while x1.len() < n {
        let p = DVec3::new(rng.unit() * 4.0 - 2.0, rng.unit() * 4.0 - 2.0, 3.0 + rng.unit() * 6.0);
        let q = r * p + t;
        if q.z > 0.5 {
            x1.push(p / p.z);
            x2.push(q / q.z);
        }
    }
    (r, t, x1, x2)
}

fn distance_up_to_sign(a: &DMat3, b: &DMat3) -> f64 {
    let (a, b) = (a.to_cols_array(), b.to_cols_array());
    let na = a.iter().map(|v| v * v).sum::<f64>().sqrt();
    let nb = b.iter().map(|v| v * v).sum::<f64>().sqrt();
    let plus: f64 = a.iter().zip(&b).map(|(x, y)| (x / na - y / nb).powi(2)).sum::<f64>().sqrt();
    let minus: f64 = a.iter().zip(&b).map(|(x, y)| (x / na + y / nb).powi(2)).sum::<f64>().sqrt();
    plus.min(minus)
}

fn rotation_angle_deg(a: &DMat3, b: &DMat3) -> f64 {
    let m = a.transpose() * *b;
    ((m.x_axis.x + m.y_axis.y + m.z_axis.z - 1.0) / 2.0).clamp(-1.0, 1.0).acos().to_degrees()
}

/// How many matches pair a keypoint of `a` with one of `b` within `px` pixels of where the
/// known warp sends it.
fn matches_right(a: &rpnet_gpu::baseline::Features, b: &rpnet_gpu::baseline::Features, matches: &[rpnet_gpu::baseline::Match], warp: impl Fn(f64, f64) -> (f64, f64), px: f64) -> usize {
    matches
        .iter()
        .filter(|m| {
            let (x, y) = warp(a.keypoints[m.a].x, a.keypoints[m.a].y);
            (b.keypoints[m.b].x - x).hypot(b.keypoints[m.b].y - y) < px
        })
        .count()
}

#[test]
fn five_point_finds_the_true_essential_matrix() {
    let mut rng = Rng::new(5);
    let trials = 500;
    let mut worst: f64 = 0.0;
    let mut solutions = 0;
    for _ in 0..trials {
        let (r, t, x1, x2) = scene(&mut rng, 5);
        let truth = essential_from_pose(r, t);
        let es = five_point(&x1.clone().try_into().unwrap(), &x2.clone().try_into().unwrap());
        solutions += es.len();
        let best = es.iter().map(|e| distance_up_to_sign(e, &truth)).fold(f64::INFINITY, f64::min);
        worst = worst.max(best);
        // Every solution satisfies the five epipolar constraints.
        for e in &es {
            for (a, b) in x1.iter().zip(&x2) {
                assert!(b.dot(*e * *a).abs() < 1e-9, "epipolar residual {}", b.dot(*e * *a));
            }
        }
    }
    assert!(worst < 1e-8, "the true E was {worst} away from the nearest solution in some trial");
    assert!(solutions >= trials && solutions <= 10 * trials, "{solutions} solutions in {trials} trials");
}

#[test]
fn pose_recovery_returns_the_true_motion() {
    let mut rng = Rng::new(6);
    for _ in 0..100 {
        let (r, t, x1, x2) = scene(&mut rng, 30);
        let e = essential_from_pose(r, t);
        let (rh, th, good) = recover_pose(&e, &x1, &x2, &[true; 30], 50.0);
        assert_eq!(good, 30);
        // Frobenius distance: an angle from acos cannot resolve below ~1e-6 deg.
        let d = (rh - r).to_cols_array().iter().map(|v| v * v).sum::<f64>().sqrt();
        assert!(d < 1e-9, "rotation off by {d} (Frobenius)");
        assert!((th - t).length() < 1e-6, "t {th} vs {t}");
    }
}

/// Pixel noise of 0.5 px at a 500 px focal, half the correspondences replaced by outliers.
#[test]
fn ransac_with_half_outliers_recovers_the_pose() {
    let mut rng = Rng::new(7);
    let focal = 500.0;
    let mut rot_errors = Vec::new();
    let mut dir_errors = Vec::new();
    let (mut refined_rot, mut refined_dir) = (Vec::new(), Vec::new());
    for _ in 0..40 {
        let (r, t, mut x1, mut x2) = scene(&mut rng, 200);
        let noise = |rng: &mut Rng| (rng.unit() - 0.5) * 2.0 * 0.5 / focal;
        for i in 0..200 {
            if i % 2 == 0 {
                x2[i] = DVec3::new(rng.unit() * 1.0 - 0.5, rng.unit() * 1.0 - 0.5, 1.0);
            } else {
                x1[i] += DVec3::new(noise(&mut rng), noise(&mut rng), 0.0);
                x2[i] += DVec3::new(noise(&mut rng), noise(&mut rng), 0.0);
            }
        }
        let fit = find_essential(&x1, &x2, &RansacConfig::opencv(1.0, focal)).expect("a model");
        let inlier_share = fit.inliers.iter().filter(|m| **m).count() as f64 / 200.0;
        assert!(inlier_share > 0.4 && inlier_share < 0.6, "inlier share {inlier_share}");
        let (rh, th, _) = recover_pose(&fit.e, &x1, &x2, &fit.inliers, 50.0);
        rot_errors.push(rotation_angle_deg(&rh, &r));
        dir_errors.push(th.dot(t).clamp(-1.0, 1.0).acos().to_degrees());
        let refined = find_essential(&x1, &x2, &RansacConfig { refine: true, ..RansacConfig::opencv(1.0, focal) }).expect("a model");
        let (rr, tr, _) = recover_pose(&refined.e, &x1, &x2, &refined.inliers, 50.0);
        refined_rot.push(rotation_angle_deg(&rr, &r));
        refined_dir.push(tr.dot(t).clamp(-1.0, 1.0).acos().to_degrees());
    }
    refined_rot.sort_by(f64::total_cmp);
    refined_dir.sort_by(f64::total_cmp);
    rot_errors.sort_by(f64::total_cmp);
    dir_errors.sort_by(f64::total_cmp);
    eprintln!("median rotation {:.3} deg, direction {:.3} deg; worst rotation {:.3} deg", rot_errors[20], dir_errors[20], rot_errors[39]);
    eprintln!("refined on the inliers: median rotation {:.3} deg, direction {:.3} deg; worst rotation {:.3} deg", refined_rot[20], refined_dir[20], refined_rot[39]);
    // The refinement fits all inliers instead of the best five. Measured: median rotation
    // 0.077 deg and direction 0.20 deg, about 5x better; asserted: at least 2x.
    assert!(refined_rot[20] <= 0.5 * rot_errors[20] && refined_dir[20] <= 0.5 * dir_errors[20], "refinement gained too little");
    // Measured: median rotation 0.41 deg, direction 1.05 deg, worst rotation 1.33 deg (no
    // refit on the inliers, as OpenCV); bounds about twice that.
    assert!(rot_errors[20] < 0.8, "median rotation error {} deg", rot_errors[20]);
    assert!(dir_errors[20] < 2.5, "median direction error {} deg", dir_errors[20]);
    assert!(rot_errors[39] < 3.0, "worst rotation error {} deg", rot_errors[39]);
}

mod features {
    use image::{Rgb, RgbImage};
    use rpnet_gpu::baseline::{match_descriptors, sift_features, surf_features, Features};

    /// A textured test card: smooth noise blobs and some edges, deterministic.
    fn card(w: u32, h: u32) -> RgbImage {
        let mut rng = rpnet_gpu::rng::Rng::new(3);
        // Elongated blobs at random orientations: structure with a direction to find.
        let blobs: Vec<(f64, f64, f64, f64, f64)> =
            (0..160).map(|_| (rng.unit() * w as f64, rng.unit() * h as f64, 2.0 + rng.unit() * 6.0, rng.unit() * std::f64::consts::PI, rng.unit() * 2.0 - 1.0)).collect();
        RgbImage::from_fn(w, h, |x, y| {
            let v: f64 = blobs
                .iter()
                .map(|(bx, by, r, th, a)| {
                    let (dx, dy) = (x as f64 - bx, y as f64 - by);
                    let (u, v) = (dx * th.cos() + dy * th.sin(), -dx * th.sin() + dy * th.cos());
                    a * (-(u * u / (9.0 * r * r) + v * v / (r * r)) / 2.0).exp()
                })
                .sum();
            let g = (128.0 + 90.0 * v).clamp(0.0, 255.0) as u8;
            Rgb([g, g, g])
        })
    }

    /// The image rotated by `deg` about its centre and scaled by `s` (bilinear), and the
    /// map from source to target pixels.
    fn warp(img: &RgbImage, deg: f64, s: f64) -> (RgbImage, impl Fn(f64, f64) -> (f64, f64)) {
        let (w, h) = (img.width() as f64, img.height() as f64);
        let (c, sn) = (deg.to_radians().cos(), deg.to_radians().sin());
        let (cx, cy) = (w / 2.0, h / 2.0);
        let fwd = move |x: f64, y: f64| {
            let (dx, dy) = (x - cx, y - cy);
            (cx + s * (c * dx - sn * dy), cy + s * (sn * dx + c * dy))
        };
        let out = RgbImage::from_fn(img.width(), img.height(), |u, v| {
            let (dx, dy) = ((u as f64 - cx) / s, (v as f64 - cy) / s);
            let (x, y) = (cx + c * dx + sn * dy, cy - sn * dx + c * dy);
            if x < 0.0 || y < 0.0 || x >= w - 1.0 || y >= h - 1.0 {
                return Rgb([128, 128, 128]);
            }
            let (x0, y0) = (x.floor() as u32, y.floor() as u32);
            let (fx, fy) = (x - x0 as f64, y - y0 as f64);
            let p = |xx: u32, yy: u32| img.get_pixel(xx, yy)[0] as f64;
            let v = p(x0, y0) * (1.0 - fx) * (1.0 - fy) + p(x0 + 1, y0) * fx * (1.0 - fy) + p(x0, y0 + 1) * (1.0 - fx) * fy + p(x0 + 1, y0 + 1) * fx * fy;
            let g = v.round() as u8;
            Rgb([g, g, g])
        });
        (out, fwd)
    }

    /// Detections (away from the border) found again within 2 px under a known rotation
    /// and scaling, and cross-checked matches landing where the warp says: shares stated
    /// per method below, with the measured values beside them.
    fn repeat_and_match(name: &str, features: fn(&RgbImage) -> Features, min_repeat: f64, min_right: f64) {
        let img = card(240, 240);
        let a = features(&img);
        assert!(a.keypoints.len() > 40, "{name}: {} keypoints", a.keypoints.len());
        for (deg, s) in [(30.0, 1.0), (0.0, 1.3), (20.0, 0.8)] {
            let (warped, fwd) = warp(&img, deg, s);
            let b = features(&warped);
            let inner: Vec<(f64, f64)> = a.keypoints.iter().map(|k| fwd(k.x, k.y)).filter(|(x, y)| *x > 30.0 && *y > 30.0 && *x < 210.0 && *y < 210.0).collect();
            let found = inner.iter().filter(|(x, y)| b.keypoints.iter().any(|k| (k.x - x).hypot(k.y - y) < 2.0)).count();
            let repeat = found as f64 / inner.len().max(1) as f64;
            let m = match_descriptors(&a.descriptors, &b.descriptors, 0, None);
            let right = super::matches_right(&a, &b, &m, &fwd, 3.0);
            let share = right as f64 / m.len().max(1) as f64;
            eprintln!("{name} rotation {deg} scale {s}: repeatability {repeat:.2} of {}, {right} of {} matches right ({share:.2})", inner.len(), m.len());
            assert!(repeat > min_repeat, "{name} rotation {deg} scale {s}: repeatability {repeat:.2} of {}", inner.len());
            assert!(share > min_right && right > 20, "{name} rotation {deg} scale {s}: {right} of {} matches right", m.len());
        }
    }

    #[test]
    fn surf_detections_repeat_and_match_under_rotation_and_scaling() {
        repeat_and_match("SURF", surf_features, 0.5, 0.7);
    }

    #[test]
    fn sift_detections_repeat_and_match_under_rotation_and_scaling() {
        repeat_and_match("SIFT", sift_features, 0.5, 0.7);
    }
}

/// Against the pinned OpenCV wheel (fixtures from scripts/make_baseline_fixtures.py).
mod against_opencv {
    use super::{distance_up_to_sign, rotation_angle_deg};
    use glam::{DMat3, DVec3};
    use rpnet_gpu::baseline::ransac::{find_essential, recover_pose, RansacConfig};
    use rpnet_gpu::baseline::{match_descriptors, sift_features};
    use serde_json::Value;
    use std::path::PathBuf;

    fn fixture(name: &str) -> PathBuf {
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/baseline").join(name)
    }

    fn json(name: &str) -> Value {
        serde_json::from_str(&std::fs::read_to_string(fixture(name)).unwrap()).unwrap()
    }

    fn mat(v: &Value) -> DMat3 {
        let r: Vec<Vec<f64>> = serde_json::from_value(v.clone()).unwrap();
        DMat3::from_cols(DVec3::new(r[0][0], r[1][0], r[2][0]), DVec3::new(r[0][1], r[1][1], r[2][1]), DVec3::new(r[0][2], r[1][2], r[2][2]))
    }

    #[test]
    fn ransac_and_pose_recovery_agree_with_opencv() {
        for case in 0..4 {
            let f = json(&format!("correspondences_{case}.json"));
            let k = mat(&f["K"]);
            let (focal, cx, cy) = (k.x_axis.x, k.z_axis.x, k.z_axis.y);
            let pts = |key: &str| -> Vec<DVec3> {
                let p: Vec<[f64; 2]> = serde_json::from_value(f[key].clone()).unwrap();
                p.iter().map(|q| DVec3::new((q[0] - cx) / focal, (q[1] - cy) / focal, 1.0)).collect()
            };
            let (x1, x2) = (pts("pts1"), pts("pts2"));
            let fit = find_essential(&x1, &x2, &RansacConfig::opencv(1.0, focal)).expect("a model");
            let theirs: Vec<u8> = serde_json::from_value(f["inliers"].clone()).unwrap();
            let agree = fit.inliers.iter().zip(&theirs).filter(|(a, b)| **a == (**b == 1)).count() as f64 / theirs.len() as f64;
            let e_dist = distance_up_to_sign(&fit.e, &mat(&f["E"]));
            let (r, t, _) = recover_pose(&fit.e, &x1, &x2, &fit.inliers, 50.0);
            let t_cv: [f64; 3] = serde_json::from_value(f["t"].clone()).unwrap();
            let dr = rotation_angle_deg(&r, &mat(&f["R"]));
            let dt = t.dot(DVec3::from(t_cv)).clamp(-1.0, 1.0).acos().to_degrees();
            eprintln!("case {case}: masks agree {agree:.3}, E distance {e_dist:.4}, R {dr:.3} deg, t {dt:.3} deg from OpenCV's");
            // The same generator, samples and scoring as OpenCV: the same model (measured:
            // masks identical, E equal to 1e-10); a point on the threshold may flip.
            assert!(agree >= 0.99, "case {case}: inlier masks agree on {agree:.3}");
            assert!(dr < 1e-3 && dt < 1e-3, "case {case}: R {dr} deg, t {dt} deg from OpenCV's");
            assert!(e_dist < 1e-6, "case {case}: E {e_dist} from OpenCV's");
        }
    }

    #[test]
    fn sift_keypoints_and_matches_agree_with_opencv() {
        for case in 0..2 {
            let f = json(&format!("sift_{case}.json"));
            let m: Vec<Vec<f64>> = serde_json::from_value(f["warp"].clone()).unwrap();
            let warp = |x: f64, y: f64| (m[0][0] * x + m[0][1] * y + m[0][2], m[1][0] * x + m[1][1] * y + m[1][2]);
            let a = sift_features(&image::open(fixture(&format!("card_{case}.png"))).unwrap().to_rgb8());
            let b = sift_features(&image::open(fixture(&format!("card_{case}_warped.png"))).unwrap().to_rgb8());
            let theirs: Vec<[f64; 4]> = serde_json::from_value(f["keypoints"].clone()).unwrap();
            // Most of OpenCV's detections have one of ours within 1.5 px.
            let near = theirs.iter().filter(|k| a.keypoints.iter().any(|o| (o.x - k[0]).hypot(o.y - k[1]) < 1.5)).count() as f64 / theirs.len() as f64;
            let ours = match_descriptors(&a.descriptors, &b.descriptors, 0, None);
            let right = super::matches_right(&a, &b, &ours, warp, 3.0);
            let kw: Vec<[f64; 4]> = serde_json::from_value(f["keypoints_warped"].clone()).unwrap();
            let cv_matches: Vec<[f64; 3]> = serde_json::from_value(f["matches"].clone()).unwrap();
            let cv_right = cv_matches
                .iter()
                .filter(|mm| {
                    let (ka, kb) = (theirs[mm[0] as usize], kw[mm[1] as usize]);
                    let (x, y) = warp(ka[0], ka[1]);
                    (kb[0] - x).hypot(kb[1] - y) < 3.0
                })
                .count();
            eprintln!(
                "case {case}: {} keypoints (OpenCV {}), {near:.2} of OpenCV's within 1.5 px of ours; right matches {right} of {} (OpenCV {cv_right} of {})",
                a.keypoints.len(),
                theirs.len(),
                ours.len(),
                cv_matches.len()
            );
            // Measured: 1.00 and 0.97 of OpenCV's keypoints near ours; 53 right matches
            // against OpenCV's 53 and 55.
            assert!(near >= 0.9, "case {case}: only {near:.2} of OpenCV's keypoints are near ours");
            assert!(right as f64 >= 0.9 * cv_right as f64, "case {case}: {right} right matches against OpenCV's {cv_right}");
        }
    }
}

/// The whole pipeline on a rendered scene: SIFT in full mode on the test pairs.
#[test]
fn sift_baseline_on_a_synthetic_scene_stays_under_its_measured_bound() {
    use rpnet_gpu::baseline::evaluate::{evaluate_pairs, FeatureKind};
    use rpnet_gpu::baseline::{BaselineConfig, Mode};
    use rpnet_gpu::data::synth::{generate, SynthConfig};
    use rpnet_gpu::metrics::Summary;
    use rpnet_gpu::data::scene_pairs::ScenePairs;
    let dir = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("rpnet-baseline-scene-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let cfg = SynthConfig { width: 320, height: 180, train_sequences: 1, test_sequences: 1, frames_per_sequence: 30, points: 20, ..SynthConfig::builtin() };
    generate(&dir, &cfg, |_, _| {}).unwrap();
    let pairs = ScenePairs::load(&dir, 1).unwrap();
    let cfg = BaselineConfig { mode: Mode::Full, ..BaselineConfig::default() };
    let out = evaluate_pairs(&dir, &pairs.test, FeatureKind::Sift, &cfg, 2, &|_, _, _| {}).unwrap();
    let s = Summary::of("SIFT", &out.iter().map(|o| o.errors).collect::<Vec<_>>());
    let floor = rpnet_gpu::metrics::floor_summary(pairs.test.iter().map(|p| p.relative()));
    eprintln!("{} pairs: median R {:.2} deg, dir {:.1} deg, {} failures (identity floor {:.2} deg)", s.pairs, s.median_rotation_deg, s.median_direction_deg, s.failures, floor.median_rotation_deg);
    assert_eq!(out.len(), pairs.test.len(), "every pair is counted");
    // Measured here on the photo-like scene (its one test walk is the hard one, past the
    // bare wall, glancing aside): 0.73 deg over 83 pairs, no failures, against an identity
    // floor of 15.7 deg (on the old, keypoint-hostile scene: 32.8 deg). A broken pipeline
    // lands near 100 deg; a weakened one (wrong K, a bad match filter) at several degrees.
    const BOUND_DEG: f64 = 3.0;
    assert!(s.median_rotation_deg < BOUND_DEG, "median rotation error {} deg", s.median_rotation_deg);
    let _ = std::fs::remove_dir_all(&dir);
}
