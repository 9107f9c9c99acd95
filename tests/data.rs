//! The data path on the real ShopFacade pose files and on synthetic scenes: parsing, the
//! relative pose, the pair rule, pair lists, the renderer's agreement with its own files,
//! and errors that name the file and line.

mod support;

use glam::DVec3;
use rpnet_gpu::data::cambridge::{read_nvm_focals, read_pose_file, Frame, Scene};
use rpnet_gpu::data::pairs::{self, generate_pairs, read_pair_list, split_validation, write_pair_list, PairRecord};
use rpnet_gpu::rng::Rng;
use rpnet_gpu::data::synth::{self, SynthConfig};
use rpnet_gpu::geometry::{rotation_angle_deg, Pose};
use rpnet_gpu::Error;
use std::path::{Path, PathBuf};

fn shop_facade() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("data/cambridge/ShopFacade")
}

/// A fresh, empty folder under the system temp dir.
fn scratch(name: &str) -> PathBuf {
    let dir = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("rpnet-test-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// A small rendered scene, made once per test binary run.
fn tiny_scene() -> &'static Path {
    static DIR: std::sync::OnceLock<PathBuf> = std::sync::OnceLock::new();
    DIR.get_or_init(|| {
        let dir = scratch("synth");
        let cfg = SynthConfig { width: 96, height: 64, train_sequences: 3, test_sequences: 1, frames_per_sequence: 45, points: 300, ..Default::default() };
        synth::generate(&dir, &cfg, |_, _| {}).unwrap();
        dir
    })
}

#[test]
fn shop_facade_pose_files_parse_with_unit_quaternions() {
    let scene = Scene::open(&shop_facade()).unwrap();
    assert_eq!((scene.train.len(), scene.test.len()), (231, 103));
    assert!(scene.train.iter().all(|f| f.sequence == "seq2"));
    for f in scene.train.iter().chain(&scene.test) {
        assert!((f.pose.rotation.length() - 1.0).abs() < 1e-12, "{}", f.image);
    }
    // The real outliers parse like any other frame.
    let outlier = scene.train.iter().find(|f| f.image == "seq2/frame00036.png").unwrap();
    assert!(outlier.pose.centre.is_finite());
}

#[test]
fn authors_pair_lists_parse_and_match_hand_checked_relative_poses() {
    let dir = shop_facade();
    let counts: Vec<usize> =
        ["train_set.txt", "validation_set.txt", "test_set.txt"].iter().map(|f| read_pair_list(&dir.join(f)).unwrap().len()).collect();
    assert_eq!(counts, [1385, 258, 607]);
    let train = read_pair_list(&dir.join("train_set.txt")).unwrap();
    let first = &train[0];
    // The foreign prefix is dropped: only the trailing seqN/frameNNNNN.png remains.
    assert_eq!((first.image_a.as_str(), first.image_b.as_str()), ("seq2/frame00104.png", "seq2/frame00122.png"));
    // Hand-checked with numpy from the raw line: T = R2 (-R1^T t1) + t2, q12 = q2 conj(q1).
    let (t, q) = first.relative();
    assert!((t - DVec3::new(-9.60297813, 1.51762858, 9.23741997)).length() < 1e-6, "{t}");
    let want_q = [0.70583828, 0.03796683, 0.70616762, -0.04096505];
    let got_q = rpnet_gpu::geometry::wxyz(q);
    for (g, w) in got_q.iter().zip(want_q) {
        assert!((g - w).abs() < 1e-7, "{got_q:?}");
    }
    assert!((rotation_angle_deg(q) - 90.20538603).abs() < 1e-5);
}

/// A scene holding the authors' split (their code's train_set.txt, validation_set.txt,
/// test_set.txt) trains and tests on it; our own lists, where written, come first; a
/// partial split is an error naming the missing file.
#[test]
fn the_authors_pair_lists_are_the_scenes_split_when_present() {
    use rpnet_gpu::data::scene_pairs::ScenePairs;
    let pairs = ScenePairs::load(&shop_facade(), 1).unwrap();
    assert_eq!([pairs.train.len(), pairs.validation.len(), pairs.test.len()], [1385, 258, 607]);
    assert!(pairs.source.starts_with("the authors' pair lists train_set.txt"), "{}", pairs.source);
    assert_eq!(pairs.train[0].image_a, "seq2/frame00104.png");

    let dir = scratch("authors-split");
    for f in ["dataset_train.txt", "dataset_test.txt", "train_set.txt", "validation_set.txt", "test_set.txt"] {
        std::fs::copy(shop_facade().join(f), dir.join(f)).unwrap();
    }
    // Our lists beside them: ours are used.
    let ours: Vec<_> = pairs.test.iter().take(5).cloned().collect();
    for (name, list) in [("pairs_train.txt", &pairs.train[..7]), ("pairs_validation.txt", &pairs.validation[..3]), ("pairs_test.txt", &ours[..])] {
        rpnet_gpu::data::pairs::write_pair_list(&dir.join(name), list).unwrap();
    }
    let with_ours = ScenePairs::load(&dir, 1).unwrap();
    assert_eq!([with_ours.train.len(), with_ours.validation.len(), with_ours.test.len()], [7, 3, 5]);
    assert!(with_ours.source.ends_with("; the authors' split beside them (train_set.txt, validation_set.txt, test_set.txt) is not used"), "{}", with_ours.source);
    assert_ne!(with_ours.fingerprint(), pairs.fingerprint());
    for name in ["pairs_train.txt", "pairs_validation.txt", "pairs_test.txt"] {
        std::fs::remove_file(dir.join(name)).unwrap();
    }
    assert_eq!(ScenePairs::load(&dir, 1).unwrap().fingerprint(), pairs.fingerprint());
    std::fs::remove_file(dir.join("validation_set.txt")).unwrap();
    let err = ScenePairs::load(&dir, 1).err().expect("a partial split is refused").to_string();
    assert!(err.contains("validation_set.txt: missing beside train_set.txt, test_set.txt"), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn pair_rule_stays_in_sequence_offsets_and_partner_count_and_is_seeded() {
    let scene = Scene::open(tiny_scene()).unwrap();
    let frames = &scene.train;
    let all: Vec<usize> = (0..frames.len()).collect();
    let pairs = generate_pairs(frames, &all, &mut Rng::new(7));
    assert!(!pairs.is_empty());
    let position = |i: usize| {
        let mut same: Vec<&Frame> = frames.iter().filter(|f| f.sequence == frames[i].sequence).collect();
        same.sort_by(|a, b| a.image.cmp(&b.image));
        same.iter().position(|f| f.image == frames[i].image).unwrap() as isize
    };
    let mut per_image = std::collections::HashMap::new();
    for &(a, b) in &pairs {
        assert_eq!(frames[a].sequence, frames[b].sequence);
        let offset = (position(a) - position(b)).unsigned_abs();
        assert!((pairs::MIN_OFFSET..=pairs::MAX_OFFSET).contains(&offset), "offset {offset}");
        *per_image.entry(a).or_insert(0) += 1;
    }
    assert!(per_image.values().all(|&n| n <= pairs::PARTNERS));
    // The middle images of a 45-frame sequence have every candidate in range: exactly 8.
    assert!(per_image.values().any(|&n| n == pairs::PARTNERS));
    assert_eq!(pairs, generate_pairs(frames, &all, &mut Rng::new(7)), "same seed, same pairs");
    assert_ne!(pairs, generate_pairs(frames, &all, &mut Rng::new(8)), "another seed, other pairs");
}

#[test]
fn validation_holds_out_the_smallest_sequence_or_a_fifth() {
    let scene = Scene::open(tiny_scene()).unwrap();
    // Three training sequences of 45 frames: ties go to the last by name.
    let (train, val) = split_validation(&scene.train, &mut Rng::new(1));
    assert_eq!(val.len(), 45);
    assert!(val.iter().all(|&i| scene.train[i].sequence == "seq3"));
    assert_eq!(train.len() + val.len(), scene.train.len());
    // One sequence (ShopFacade): a random 20 %.
    let shop = Scene::open(&shop_facade()).unwrap();
    let (train, val) = split_validation(&shop.train, &mut Rng::new(1));
    assert_eq!(val.len(), 46);
    assert_eq!(train.len(), 185);
}

#[test]
fn a_pair_list_written_and_read_back_is_identical() {
    let dir = scratch("pairlist");
    let records = read_pair_list(&shop_facade().join("test_set.txt")).unwrap();
    let path = dir.join("pairs.txt");
    write_pair_list(&path, &records).unwrap();
    let back = read_pair_list(&path).unwrap();
    assert_eq!(back.len(), records.len());
    for (a, b) in records.iter().zip(&back) {
        assert_eq!((&a.image_a, &a.image_b), (&b.image_a, &b.image_b));
        for (p, q) in [(a.pose_a, b.pose_a), (a.pose_b, b.pose_b)] {
            assert!((p.centre - q.centre).length() < 1e-6 && p.rotation.dot(q.rotation).abs() > 1.0 - 1e-10);
        }
    }
    // Written once more from what was read, the file is byte-identical.
    let again = dir.join("again.txt");
    write_pair_list(&again, &back).unwrap();
    assert_eq!(std::fs::read(&path).unwrap(), std::fs::read(&again).unwrap());
}

#[test]
fn a_rendered_scene_agrees_with_its_own_pose_files() {
    let dir = tiny_scene();
    let scene = Scene::open(dir).unwrap();
    let focals = read_nvm_focals(&dir.join("reconstruction.nvm")).unwrap();
    let (names, points) = synth::read_nvm_points(&dir.join("reconstruction.nvm")).unwrap();
    assert!(points.len() > 100, "{} points", points.len());
    let frames: std::collections::HashMap<String, &Frame> = scene.train.iter().chain(&scene.test).map(|f| (f.image.clone(), f)).collect();
    let (cx, cy) = (48.0, 32.0);
    for p in &points {
        let image = names[p.frame].replace(".jpg", ".png");
        let frame = frames[&image];
        let focal = focals[&image];
        // Project with the pose and focal read back from the files.
        let x = frame.pose.to_camera(p.position);
        assert!(x.z > 0.0);
        let (u, v) = (focal * x.x / x.z + cx, focal * x.y / x.z + cy);
        let (mu, mv) = (p.offset.0 + cx, p.offset.1 + cy);
        assert!((u - mu).abs() < 0.01 && (v - mv).abs() < 0.01, "{image}: projects to ({u}, {v}), drawn at ({mu}, {mv})");
        // And the frame on disk has the point's colour at that pixel.
        let img = image::open(dir.join(&image)).unwrap().to_rgb8();
        assert_eq!(img.get_pixel(mu.round() as u32, mv.round() as u32).0, p.colour, "{image} at ({mu}, {mv})");
    }
}

#[test]
fn synthesis_is_deterministic_and_follows_real_trajectories() {
    let cfg = SynthConfig { width: 32, height: 24, train_sequences: 1, test_sequences: 1, frames_per_sequence: 3, points: 10, ..Default::default() };
    let (a, b) = (scratch("det-a"), scratch("det-b"));
    synth::generate(&a, &cfg, |_, _| {}).unwrap();
    synth::generate(&b, &cfg, |_, _| {}).unwrap();
    for f in ["dataset_train.txt", "dataset_test.txt", "reconstruction.nvm", "seq1/frame00002.png", "seq2/frame00003.png"] {
        assert_eq!(std::fs::read(a.join(f)).unwrap(), std::fs::read(b.join(f)).unwrap(), "{f}");
    }
    // Along ShopFacade's own trajectories: same frame names, same poses (to 6 decimals).
    let out = scratch("shop");
    let cfg = SynthConfig { width: 24, height: 16, points: 20, poses: Some(shop_facade()), ..Default::default() };
    let summary = synth::generate(&out, &cfg, |_, _| {}).unwrap();
    assert_eq!((summary.train_frames, summary.test_frames), (231, 103));
    let real = read_pose_file(&shop_facade().join("dataset_test.txt")).unwrap();
    let synth = read_pose_file(&out.join("dataset_test.txt")).unwrap();
    let by_name: std::collections::HashMap<&str, &Pose> = synth.iter().map(|f| (f.image.as_str(), &f.pose)).collect();
    for f in &real {
        let p = by_name[f.image.as_str()];
        assert!((p.centre - f.pose.centre).length() < 1e-5 && p.rotation.dot(f.pose.rotation).abs() > 1.0 - 1e-9, "{}", f.image);
    }
}

fn expect_input_error(r: rpnet_gpu::Result<impl std::fmt::Debug>, file: &Path, line: Option<usize>, mentions: &str) {
    let err = r.expect_err("expected an input error");
    match &err {
        Error::Input { file: f, line: l, detail } => {
            assert_eq!(f, &file.display().to_string());
            assert_eq!(*l, line, "{err}");
            assert!(detail.contains(mentions), "{err} should mention {mentions:?}");
        }
        other => panic!("expected Error::Input, got {other}"),
    }
    if let Some(line) = line {
        assert!(err.to_string().starts_with(&format!("{}:{line}: ", file.display())), "{err}");
    }
}

#[test]
fn bad_pose_files_name_the_file_and_line() {
    let dir = scratch("bad");
    let header = "Visual Landmark Dataset V1\nImageFile, Camera Position [X Y Z W P Q R]\n\n";
    let write = |name: &str, body: &str| {
        let p = dir.join(name);
        std::fs::write(&p, format!("{header}{body}")).unwrap();
        p
    };
    let ok = "seq1/frame00001.png 1 2 3 1 0 0 0\n";
    let p = write("short.txt", &format!("{ok}seq1/frame00002.png 1 2 3 1 0 0\n"));
    expect_input_error(read_pose_file(&p), &p, Some(5), "found 7 fields");
    let p = write("nan.txt", &format!("{ok}{ok}seq1/frame00003.png 1 2 x3 1 0 0 0\n"));
    expect_input_error(read_pose_file(&p), &p, Some(6), "field Z is not a number");
    let p = write("zeroq.txt", "seq1/frame00001.png 1 2 3 0 0 0 0\n");
    expect_input_error(read_pose_file(&p), &p, Some(4), "quaternion is zero");
    let p = write("hugeq.txt", &format!("{ok}seq1/frame00002.png 1 2 3 1e200 1e200 0 0\n"));
    expect_input_error(read_pose_file(&p), &p, Some(5), "norm overflows");
    let p = dir.join("noheader.txt");
    std::fs::write(&p, format!("{ok}{ok}{ok}{ok}")).unwrap();
    expect_input_error(read_pose_file(&p), &p, Some(1), "is the header missing?");
    let p = write("noseq.txt", "frame00001.png 1 2 3 1 0 0 0\n");
    expect_input_error(read_pose_file(&p), &p, Some(4), "no sequence folder");
    let p = dir.join("empty.txt");
    std::fs::write(&p, "").unwrap();
    expect_input_error(read_pose_file(&p), &p, None, "empty");
    let p = dir.join("missing.txt");
    expect_input_error(read_pose_file(&p), &p, None, "cannot read");
    let p = write("badpair.txt", "a/seq1/frame1.png 1 2 3 1 0 0 0 seq1/frame2.png 1 2 3 1 0 0\n");
    expect_input_error(read_pair_list(&p), &p, Some(4), "expected 16 fields");
}

#[test]
fn nvm_focals_are_keyed_by_the_frame_names() {
    let focals = read_nvm_focals(&tiny_scene().join("reconstruction.nvm")).unwrap();
    let f = focals["seq1/frame00001.png"];
    assert!((f - SynthConfig { width: 96, ..Default::default() }.focal()).abs() < 1e-5);
    let dir = scratch("nvm");
    let p = dir.join("bad.nvm");
    std::fs::write(&p, "NVM_V3\n\n2\nseq1/frame00001.jpg\t500 1 0 0 0 0 0 0 0 0\nseq1/frame00002.jpg\tabc 1 0 0 0 0 0 0 0 0\n").unwrap();
    expect_input_error(read_nvm_focals(&p), &p, Some(5), "focal length is not a number");
}

#[test]
fn pair_records_from_frames_keep_their_poses() {
    let scene = Scene::open(&shop_facade()).unwrap();
    let r = PairRecord::from_frames(&scene.test[0], &scene.test[10]);
    let (t, _) = r.relative();
    assert!((t.length() - (scene.test[0].pose.centre - scene.test[10].pose.centre).length()).abs() < 1e-9);
}

mod preprocessing_and_loading {
    use super::*;
    use rpnet_gpu::data::loader::{Loader, LoaderConfig};
    use rpnet_gpu::data::preprocess::{self, centre_window, random_window, resized_size, to_network_input, window_along, MeanImage, Window};

    fn pairs_of(scene: &Scene, n: usize) -> Vec<PairRecord> {
        let all: Vec<usize> = (0..scene.train.len()).collect();
        generate_pairs(&scene.train, &all, &mut Rng::new(3)).into_iter().take(n).map(|(a, b)| PairRecord::from_frames(&scene.train[a], &scene.train[b])).collect()
    }

    /// The tiny scene, opened, with its training mean image: what every loader test feeds.
    fn loader_inputs() -> (&'static Path, Scene, MeanImage) {
        let dir = tiny_scene();
        let scene = Scene::open(dir).unwrap();
        let mean = MeanImage::for_scene(dir, &scene.train, 2, preprocess::SHORT_SIDE).unwrap();
        (dir, scene, mean)
    }

    #[test]
    fn sizes_and_crop_windows() {
        assert_eq!(resized_size(1920, 1080, 256), (455, 256));
        assert_eq!(resized_size(1080, 1920, 256), (256, 455));
        assert_eq!(resized_size(96, 64, 256), (384, 256));
        assert_eq!(centre_window(455, 256, 224), Window { x: 115, y: 16 });
        // Crops along the long side: 0.5 is the centre crop exactly (odd slack included),
        // the ends touch the frame's edges, a portrait frame moves along y.
        assert_eq!(window_along(455, 256, 224, 0.5), centre_window(455, 256, 224));
        assert_eq!(window_along(130, 73, 64, 0.5), centre_window(130, 73, 64));
        assert_eq!(window_along(455, 256, 224, 0.0), Window { x: 0, y: 16 });
        assert_eq!(window_along(455, 256, 224, 1.0), Window { x: 231, y: 16 });
        assert_eq!(window_along(256, 455, 224, 1.0), Window { x: 16, y: 231 });
        assert_eq!(window_along(455, 256, 224, 2.0), Window { x: 231, y: 16 }, "clamped");
        let mut rng = Rng::new(5);
        let windows: Vec<Window> = (0..200).map(|_| random_window(455, 256, 224, &mut rng)).collect();
        assert!(windows.iter().all(|w| w.x <= 231 && w.y <= 32));
        assert!(windows.iter().any(|w| w.x == 0) || windows.iter().any(|w| w.x > 200), "windows spread over the range");
        let mut again = Rng::new(5);
        assert_eq!(windows[0], random_window(455, 256, 224, &mut again), "seeded");
    }

    #[test]
    fn network_input_is_bgr_chw_minus_the_mean() {
        let mut img = image::RgbImage::new(4, 3);
        for (x, y, p) in img.enumerate_pixels_mut() {
            *p = image::Rgb([(10 * x + y) as u8, 100, (200 + x) as u8]);
        }
        let mean = MeanImage { width: 4, height: 3, images: 1, data: vec![1.0; 36] };
        let mut out = vec![0.0; 3 * 2 * 2];
        to_network_input(&img, &mean, Window { x: 1, y: 1 }, 2, &mut out).unwrap();
        // Channel 0 is blue, 1 green, 2 red; pixel (row 0, col 1) of the crop is image (2, 1).
        assert_eq!(out[1], (200 + 2) as f32 - 1.0);
        assert_eq!(out[4 + 1], 100.0 - 1.0);
        assert_eq!(out[8 + 1], (10 * 2 + 1) as f32 - 1.0);
        assert!(to_network_input(&img, &mean, Window { x: 3, y: 0 }, 2, &mut out).is_err(), "crop past the edge");
    }

    /// The mean's centre crop, as a mean image and as the network's BGR CHW planes, and a
    /// photo's test-time input (resize, centre crop, minus that crop of the mean).
    #[test]
    fn the_centre_crop_of_the_mean_and_of_a_photo() {
        let data: Vec<f32> = (0..5 * 4 * 3).map(|i| i as f32).collect();
        let mean = MeanImage { width: 5, height: 4, images: 1, data };
        let c = mean.centre_crop(2);
        // Window (1, 1): rows 1 and 2, columns 1 and 2 of the 5-wide HWC image.
        assert_eq!(c.data, vec![18.0, 19.0, 20.0, 21.0, 22.0, 23.0, 33.0, 34.0, 35.0, 36.0, 37.0, 38.0]);
        assert_eq!(mean.centre_crop_bgr_chw(2), vec![20.0, 23.0, 35.0, 38.0, 19.0, 22.0, 34.0, 37.0, 18.0, 21.0, 33.0, 36.0]);
        // A photo already at the mean's size: its input is the loader's centre crop.
        let mut img = image::RgbImage::new(5, 4);
        for (x, y, p) in img.enumerate_pixels_mut() {
            *p = image::Rgb([(7 * x + y) as u8, (x * y) as u8, 200]);
        }
        let (mut got, mut want) = (vec![0.0; 12], vec![0.0; 12]);
        preprocess::centre_input(&img, &mean, 4, 2, &mut got).unwrap();
        to_network_input(&img, &mean, centre_window(5, 4, 2), 2, &mut want).unwrap();
        assert_eq!(got, want);
        // A frame of the mean's shape takes the mean's own window, wherever the crop is.
        let centre = mean.centre_crop(2);
        let mut any = vec![0.0; 12];
        for w in [Window { x: 0, y: 0 }, Window { x: 3, y: 2 }, centre_window(5, 4, 2)] {
            preprocess::to_network_input_any(&img, &mean, &centre, w, 2, &mut any).unwrap();
            to_network_input(&img, &mean, w, 2, &mut want).unwrap();
            assert_eq!(any, want, "{w:?}");
        }
        // A frame of another shape (6x4 here) takes the mean's centre crop at any window:
        // at its centre that is the photo's `centre_input`.
        let mut wide = image::RgbImage::new(6, 4);
        for (x, y, p) in wide.enumerate_pixels_mut() {
            *p = image::Rgb([(9 * x + y) as u8, (x + 3 * y) as u8, 50]);
        }
        preprocess::to_network_input_any(&wide, &mean, &centre, centre_window(6, 4, 2), 2, &mut any).unwrap();
        preprocess::centre_input(&wide, &mean, 4, 2, &mut got).unwrap();
        assert_eq!(any, got);
        preprocess::to_network_input_any(&wide, &mean, &centre, Window { x: 4, y: 0 }, 2, &mut any).unwrap();
        let corner = image::imageops::crop_imm(&wide, 4, 0, 2, 2).to_image();
        to_network_input(&corner, &centre, Window { x: 0, y: 0 }, 2, &mut want).unwrap();
        assert_eq!(any, want);
        assert!(preprocess::to_network_input_any(&wide, &mean, &centre, Window { x: 5, y: 0 }, 2, &mut any).is_err(), "crop past the edge");
    }

    /// A photo unlike the training frames is named for what differs; one like them for
    /// nothing. The training frames here: 1920x1080 read at 73 (130x73).
    #[test]
    fn photos_unlike_the_training_frames_are_named_and_tiny_ones_refused() {
        let mean = MeanImage { width: 130, height: 73, images: 1, data: vec![0.0; 130 * 73 * 3] };
        let warn = |w, h| preprocess::photo_warnings(w, h, &mean, 73);
        for (w, h) in [(1920, 1080), (130, 73), (1280, 720), (455, 256), (1820, 1024)] {
            assert_eq!(warn(w, h), Vec::<String>::new(), "{w}x{h}");
        }
        let portrait = warn(1080, 1920);
        assert_eq!(portrait.len(), 1, "{portrait:?}");
        assert!(portrait[0].contains("1080x1920, portrait") && portrait[0].contains("landscape frames of 1.78:1 (130x73"), "{portrait:?}");
        assert!(warn(600, 600)[0].contains("square"), "{:?}", warn(600, 600));
        let four_thirds = warn(640, 480);
        assert_eq!(four_thirds.len(), 1, "{four_thirds:?}");
        assert!(four_thirds[0].contains("640x480 (1.33:1) is not the training frames'"), "{four_thirds:?}");
        assert_eq!(warn(1920, 1200).len(), 1, "16:10 is another shape");
        let small = warn(64, 36);
        assert_eq!(small.len(), 1, "{small:?}");
        assert!(small[0].contains("short side is 36 pixels, under the 73") && small[0].contains("upscaled 2.0x"), "{small:?}");
        assert_eq!(warn(36, 64).len(), 2, "portrait and upscaled");

        // A grey photo is named for a network trained on colour frames, not for one
        // trained on grey frames; a colour photo never. A grey JPEG's channels decode a
        // level or two apart: still grey.
        let grey = image::RgbImage::from_fn(130, 73, |x, y| { let v = (x * 2 + y) as u8; image::Rgb([v, v.saturating_add(2), v]) });
        let colour = image::RgbImage::from_fn(130, 73, |x, y| image::Rgb([(x * 2) as u8, (y * 3) as u8, 90]));
        let mut colour_mean = mean.clone();
        colour_mean.data.iter_mut().enumerate().for_each(|(i, v)| *v = [120.0, 100.0, 80.0][i % 3]);
        assert!(preprocess::is_grey(&grey) && !preprocess::is_grey(&colour));
        let mut one_pixel = grey.clone();
        one_pixel.put_pixel(3, 5, image::Rgb([200, 40, 40]));
        assert!(!preprocess::is_grey(&one_pixel), "one coloured pixel is colour");
        let said = preprocess::colour_warning(&grey, &colour_mean).expect("grey for a colour network");
        assert!(said.contains("grey") && said.contains("colour frames"), "{said}");
        assert_eq!(preprocess::colour_warning(&grey, &mean), None, "trained on grey frames (a grey mean)");
        assert_eq!(preprocess::colour_warning(&colour, &colour_mean), None);

        let path = Path::new("photo.png");
        for (w, h) in [(1, 1), (7, 100), (100, 7)] {
            let err = preprocess::refuse_tiny(path, &image::RgbImage::new(w, h), "").unwrap_err().to_string();
            assert!(err.contains("photo.png") && err.contains(&format!("{w}x{h}, too small")), "{err}");
        }
        preprocess::refuse_tiny(path, &image::RgbImage::new(8, 8), "").unwrap();
    }

    #[test]
    fn the_mean_image_is_cached_beside_the_scene_and_refreshed_when_the_split_or_a_frame_changes() {
        let dir = scratch("mean");
        let cfg = SynthConfig { width: 64, height: 48, train_sequences: 1, test_sequences: 1, frames_per_sequence: 4, points: 5, ..Default::default() };
        synth::generate(&dir, &cfg, |_, _| {}).unwrap();
        let scene = Scene::open(&dir).unwrap();
        let mean = MeanImage::for_scene(&dir, &scene.train, 2, preprocess::SHORT_SIDE).unwrap();
        assert_eq!((mean.width, mean.height, mean.images), (341, 256, 4));
        // Straight from the definition: the average of the resized frames.
        let frames: Vec<image::RgbImage> = scene.train.iter().map(|f| preprocess::load_resized(&dir, &f.image, "", preprocess::SHORT_SIDE).unwrap()).collect();
        let i = 1000;
        let want: f64 = frames.iter().map(|f| f.as_raw()[i] as f64).sum::<f64>() / 4.0;
        assert!((mean.data[i] as f64 - want).abs() < 1e-4);
        assert!(MeanImage::cache_path(&dir, preprocess::SHORT_SIDE).exists());
        // The cache is used while the split and its frames are unchanged: a value planted
        // in it comes back.
        let cache = MeanImage::cache_path(&dir, preprocess::SHORT_SIDE);
        let mut bytes = std::fs::read(&cache).unwrap();
        let n = bytes.len();
        bytes[n - 4..].copy_from_slice(&7.5f32.to_le_bytes());
        std::fs::write(&cache, &bytes).unwrap();
        assert_eq!(MeanImage::for_scene(&dir, &scene.train, 2, preprocess::SHORT_SIDE).unwrap().data.last(), Some(&7.5));
        // A frame gone invalidates it: recomputing meets the missing frame.
        std::fs::remove_file(dir.join(&scene.train[0].image)).unwrap();
        let err = MeanImage::for_scene(&dir, &scene.train, 2, preprocess::SHORT_SIDE).unwrap_err().to_string();
        assert!(err.contains(&scene.train[0].image) && err.contains("cannot open image") && err.contains("dataset_train.txt:4"), "{err}");
        // So does a changed split.
        let listing = dir.join("dataset_train.txt");
        let mut text = std::fs::read_to_string(&listing).unwrap();
        text.push('\n');
        std::fs::write(&listing, text).unwrap();
        let err = MeanImage::for_scene(&dir, &scene.train, 2, preprocess::SHORT_SIDE).unwrap_err().to_string();
        assert!(err.contains(&scene.train[0].image) && err.contains("cannot open image") && err.contains("dataset_train.txt:4"), "{err}");
        // A frame of another shape (portrait among landscape frames) cannot be averaged in.
        image::RgbImage::new(48, 64).save(dir.join(&scene.train[0].image)).unwrap();
        let err = MeanImage::compute(&dir, &scene.train, 1, preprocess::SHORT_SIDE).unwrap_err().to_string();
        assert!(err.contains("resized to 341x256 but other frames are 256x341") || err.contains("resized to 256x341 but other frames are 341x256"), "{err}");
        assert!(err.contains("dataset_train.txt:"), "names where the frame is listed: {err}");
        // On several workers the shapes may meet only when the partial sums are added.
        let err = MeanImage::compute(&dir, &scene.train, 3, preprocess::SHORT_SIDE).unwrap_err().to_string();
        assert!(err.contains("resize"), "{err}");
    }

    #[test]
    fn loader_batches_are_ordered_shaped_and_reproducible() {
        let (dir, scene, mean) = loader_inputs();
        let pairs = pairs_of(&scene, 10);
        let cfg = LoaderConfig { batch_pairs: 4, workers: 3, crop: 224, seed: 9, epochs: Some(2), ..Default::default() };
        let run = |cfg: LoaderConfig| -> Vec<rpnet_gpu::data::loader::Batch> {
            Loader::start(dir.to_path_buf(), pairs.clone(), mean.clone(), cfg).unwrap().map(|b| b.unwrap()).collect()
        };
        let a = run(cfg.clone());
        assert_eq!(a.len(), 6, "3 batches per epoch (4 + 4 + 2), 2 epochs");
        assert_eq!(a.iter().map(|b| b.index).collect::<Vec<_>>(), (0..6).collect::<Vec<_>>());
        assert_eq!(a[0].images.len(), 2 * 4 * 3 * 224 * 224);
        assert_eq!(a[2].pairs.len(), 2);
        // Each epoch holds every pair once.
        let mut seen: Vec<String> = a[..3].iter().flat_map(|b| b.pairs.iter().map(|p| format!("{}>{}", p.image_a, p.image_b))).collect();
        seen.sort();
        let mut want: Vec<String> = pairs.iter().map(|p| format!("{}>{}", p.image_a, p.image_b)).collect();
        want.sort();
        assert_eq!(seen, want);
        let b = run(cfg.clone());
        assert!(a.iter().zip(&b).all(|(x, y)| x.images == y.images), "same seed, same batches");
        let c = run(LoaderConfig { seed: 10, ..cfg.clone() });
        assert!(a.iter().zip(&c).any(|(x, y)| x.images != y.images), "another seed, other crops and order");
        // Test mode: the list's order and centre crops, independent of the seed.
        let t1 = run(LoaderConfig { train: false, epochs: Some(1), ..cfg.clone() });
        let t2 = run(LoaderConfig { train: false, epochs: Some(1), seed: 77, ..cfg });
        assert_eq!(t1[0].pairs[0].image_a, pairs[0].image_a);
        assert!(t1.iter().zip(&t2).all(|(x, y)| x.images == y.images));
    }

    #[test]
    fn the_same_window_crops_both_images_alike_unless_asked_otherwise() {
        let (dir, scene, mean) = loader_inputs();
        // A pair of one frame with itself: identical halves exactly when the windows agree.
        let f = &scene.train[0];
        let pairs = vec![PairRecord::from_frames(f, f); 6];
        let halves_equal = |same_window: bool| {
            let cfg = LoaderConfig { batch_pairs: 6, workers: 1, same_window, seed: 4, ..Default::default() };
            let batch = Loader::start(dir.to_path_buf(), pairs.clone(), mean.clone(), cfg).unwrap().next().unwrap().unwrap();
            let half = batch.images.len() / 2;
            batch.images[..half] == batch.images[half..]
        };
        assert!(halves_equal(true));
        assert!(!halves_equal(false));
    }

    #[test]
    fn mirrored_pairs_are_the_plain_batch_flipped_with_mirrored_poses() {
        let (dir, scene, mean) = loader_inputs();
        let pairs = pairs_of(&scene, 10);
        let crop = 64usize;
        let first = |cfg: LoaderConfig| Loader::start(dir.to_path_buf(), pairs.clone(), mean.clone(), cfg).unwrap().next().unwrap().unwrap();
        let cfg = LoaderConfig { batch_pairs: 10, workers: 1, crop: crop as u32, seed: 3, ..Default::default() };
        let plain = first(cfg.clone());
        let mirrored = first(LoaderConfig { mirror: true, ..cfg.clone() });
        let per_image = 3 * crop * crop;
        let image = |b: &rpnet_gpu::data::loader::Batch, i: usize| b.images[i * per_image..(i + 1) * per_image].to_vec();
        let flipped = |v: Vec<f32>| -> Vec<f32> { v.chunks(crop).flat_map(|row| row.iter().rev().copied()).collect() };
        let mut flips = 0;
        for slot in 0..10 {
            let (p, m) = (&plain.pairs[slot], &mirrored.pairs[slot]);
            assert_eq!((&p.image_a, &p.image_b), (&m.image_a, &m.image_b), "the same pairs in the same order");
            let is_flipped = m.pose_a != p.pose_a;
            for i in [slot, 10 + slot] {
                let want = if is_flipped { flipped(image(&plain, i)) } else { image(&plain, i) };
                assert_eq!(image(&mirrored, i), want, "slot {slot}");
            }
            if is_flipped {
                flips += 1;
                assert_eq!((m.pose_a, m.pose_b), (p.pose_a.mirrored(), p.pose_b.mirrored()));
            }
        }
        assert!((2..=8).contains(&flips), "about half the pairs flipped, got {flips} of 10");
        // Evaluation never flips.
        let eval = LoaderConfig { train: false, mirror: true, ..cfg };
        let (a, b) = (first(LoaderConfig { mirror: false, ..eval.clone() }), first(eval));
        assert!(a.images == b.images && a.pairs.iter().zip(&b.pairs).all(|(x, y)| x.pose_a == y.pose_a));
    }

    /// Each image's CropView says where its window sits: the batch's pixels are the resized
    /// frame cropped at the window it names, mirrored pairs negate dx, centre crops sit at
    /// the centre, and scale is the resized width over the width on disk.
    #[test]
    fn each_crop_view_names_its_window() {
        let (dir, scene, mean) = loader_inputs();
        let pairs = pairs_of(&scene, 6);
        let crop = 96u32;
        let per_image = (3 * crop * crop) as usize;
        let first = |cfg: LoaderConfig| Loader::start(dir.to_path_buf(), pairs.clone(), mean.clone(), cfg).unwrap().next().unwrap().unwrap();
        let cfg = LoaderConfig { batch_pairs: 6, workers: 1, crop, seed: 8, same_window: false, ..Default::default() };
        let batch = first(cfg.clone());
        assert_eq!(batch.crops.len(), 12);
        let disk_width = image::open(dir.join(&pairs[0].image_a)).unwrap().width();
        let mut moved = 0;
        for (i, view) in batch.crops.iter().enumerate() {
            let pair = &batch.pairs[i % 6];
            let name = if i < 6 { &pair.image_a } else { &pair.image_b };
            let frame = preprocess::load_resized(dir, name, "", preprocess::SHORT_SIDE).unwrap();
            assert!((view.scale - frame.width() as f64 / disk_width as f64).abs() < 1e-12);
            let x = view.dx + frame.width() as f64 / 2.0 - crop as f64 / 2.0;
            let y = view.dy + frame.height() as f64 / 2.0 - crop as f64 / 2.0;
            assert!(x.fract() == 0.0 && y.fract() == 0.0 && x >= 0.0 && y >= 0.0, "{view:?}");
            let mut want = vec![0.0; per_image];
            to_network_input(&frame, &mean, Window { x: x as u32, y: y as u32 }, crop, &mut want).unwrap();
            assert_eq!(&batch.images[i * per_image..(i + 1) * per_image], &want[..], "image {i}: {view:?}");
            moved += (view.dx.abs() > 1.0) as usize;
        }
        assert!(moved > 0, "random windows leave the centre");
        let mirrored = first(LoaderConfig { mirror: true, ..cfg.clone() });
        for i in 0..12 {
            let flipped = mirrored.pairs[i % 6].pose_a != batch.pairs[i % 6].pose_a;
            let want = if flipped { -batch.crops[i].dx } else { batch.crops[i].dx };
            assert_eq!((mirrored.crops[i].dx, mirrored.crops[i].dy), (want, batch.crops[i].dy));
        }
        let centre = first(LoaderConfig { train: false, ..cfg });
        assert!(centre.crops.iter().all(|v| v.dx.abs() <= 0.5 && v.dy.abs() <= 0.5), "{:?}", centre.crops);
    }

    /// Loaders given one FrameCache decode each frame once between them (`eval --crops N`
    /// runs one per crop position) and produce what loaders of their own would.
    #[test]
    fn loaders_sharing_a_frame_cache_decode_each_frame_once() {
        let (dir, scene, mean) = loader_inputs();
        let pairs = pairs_of(&scene, 8);
        let frames: std::collections::HashSet<&String> = pairs.iter().flat_map(|p| [&p.image_a, &p.image_b]).collect();
        let cache = rpnet_gpu::data::loader::FrameCache::new();
        let all = |cfg: LoaderConfig, cache: Option<&rpnet_gpu::data::loader::FrameCache>| -> Vec<f32> {
            let loader = match cache {
                Some(c) => Loader::start_with_cache(dir.to_path_buf(), pairs.clone(), mean.clone(), cfg, c.clone()),
                None => Loader::start(dir.to_path_buf(), pairs.clone(), mean.clone(), cfg),
            };
            loader.unwrap().flat_map(|b| b.unwrap().images).collect()
        };
        let at = |long_side_at: f64| LoaderConfig { batch_pairs: 3, workers: 1, crop: 96, train: false, long_side_at, ..Default::default() };
        let (left, right) = (all(at(0.0), Some(&cache)), all(at(1.0), Some(&cache)));
        assert_eq!(cache.decodes(), frames.len(), "each of the {} frames decoded once over both loaders", frames.len());
        assert_eq!(left, all(at(0.0), None));
        assert_eq!(right, all(at(1.0), None));
        assert_ne!(left, right, "the two crop positions differ");
    }

    #[test]
    fn missing_and_corrupt_images_name_the_file_and_the_listing_line() {
        let dir = scratch("badimg");
        let cfg = SynthConfig { width: 64, height: 48, train_sequences: 1, test_sequences: 1, frames_per_sequence: 3, points: 5, ..Default::default() };
        synth::generate(&dir, &cfg, |_, _| {}).unwrap();
        let scene = Scene::open(&dir).unwrap();
        let mean = MeanImage::for_scene(&dir, &scene.train, 1, preprocess::SHORT_SIDE).unwrap();
        let list = dir.join("pairs.txt");
        write_pair_list(&list, &[PairRecord::from_frames(&scene.train[0], &scene.train[1])]).unwrap();
        let pairs = read_pair_list(&list).unwrap();
        std::fs::write(dir.join(&scene.train[1].image), b"\x89PNG\r\n\x1a\nthis is not a png").unwrap();
        let err = Loader::start(dir.clone(), pairs.clone(), mean.clone(), LoaderConfig::default()).unwrap().next().unwrap().unwrap_err().to_string();
        assert!(err.contains(&scene.train[1].image) && err.contains("cannot decode image") && err.contains("pairs.txt:4"), "{err}");
        std::fs::remove_file(dir.join(&scene.train[0].image)).unwrap();
        let err = Loader::start(dir.clone(), pairs, mean, LoaderConfig::default()).unwrap().next().unwrap().unwrap_err().to_string();
        assert!(err.contains(&scene.train[0].image) && err.contains("cannot open image") && err.contains("pairs.txt:4"), "{err}");
    }
}

/// The renderer does not alias: a frame of fine, distant detail agrees with the average of
/// 8 x 8 point samples per pixel (the frame rendered 8 times larger, box-filtered down)
/// far better than one unfiltered sample per pixel does. Compared in linear radiance,
/// which is what a pixel averages.
#[test]
fn rendered_frames_are_antialiased() {
    use rpnet_gpu::data::synth::camera::{render_radiance, Camera};
    use rpnet_gpu::data::synth::{look, HardCases, World};
    let world = World::street(4, true, HardCases { textureless: 0.0, repetitive: 0.0 }, false);
    // Looking down the street: facades from a few metres to a hundred, at grazing angles.
    let pose = look(glam::DVec3::new(-30.0, 1.0, 1.6), 0.35, 0.05);
    let (w, h, k) = (160usize, 90usize, 8usize);
    let cam = |w: usize, h: usize| Camera { pose, width: w as u32, height: h as u32, focal: w as f64 / 2.0 / 30f64.to_radians().tan() };
    let filtered = render_radiance(&world, &cam(w, h), 1.0, true);
    let unfiltered = render_radiance(&world, &cam(w, h), 1.0, false);
    // Small-frame coordinate u is big-frame coordinate k u (both principal points at the
    // frame centre), so small pixel x's box [x - 1/2, x + 1/2) holds big pixels
    // k x - k/2 .. k x + k/2 - 1. The border pixels, whose boxes leave the big frame, are skipped.
    let big = render_radiance(&world, &cam(w * k, h * k), 1.0, false);
    let (mut good, mut aliased, mut n) = (0.0, 0.0, 0.0);
    for y in 1..h - 1 {
        for x in 1..w - 1 {
            let mut mean = [0.0f64; 3];
            for j in 0..k {
                for i in 0..k {
                    let c = big[(y * k - k / 2 + j) * w * k + x * k - k / 2 + i];
                    for ch in 0..3 {
                        mean[ch] += c[ch] / (k * k) as f64;
                    }
                }
            }
            for ch in 0..3 {
                good += (filtered[y * w + x][ch] - mean[ch]).abs();
                aliased += (unfiltered[y * w + x][ch] - mean[ch]).abs();
                n += 1.0;
            }
        }
    }
    let (good, aliased) = (good / n, aliased / n);
    eprintln!("mean abs difference from 64 samples per pixel (linear radiance): filtered {good:.4}, one point sample {aliased:.4}");
    assert!(good < 0.5 * aliased, "filtered {good:.4} against one sample's {aliased:.4}");
}

/// Pair kinds from the geometry: a view overlaps itself fully; a camera turned around
/// shares nothing; the kinds file lists every test pair of the pair rule, both orders.
#[test]
fn pair_kinds_follow_the_geometry_and_cover_every_test_pair() {
    use rpnet_gpu::data::synth::camera::Camera;
    use rpnet_gpu::data::synth::kinds::{self, footprint, kind_of, measure, PairKind};
    use rpnet_gpu::data::synth::{look, HardCases, World};
    let world = World::street(4, true, HardCases { textureless: 0.0, repetitive: 0.0 }, true);
    let cam = |x: f64, yaw: f64| Camera { pose: look(glam::DVec3::new(x, 0.0, 1.6), yaw, 0.05), width: 160, height: 90, focal: 139.0 };
    let (a, b) = (cam(-10.0, 1.1), cam(-10.0, 1.1 + std::f64::consts::PI));
    let (fa, fb) = (footprint(&world, &a), footprint(&world, &b));
    let (same, _, _) = measure(&world, (&a, &fa), (&a, &fa));
    let (opposite, _, _) = measure(&world, (&a, &fa), (&b, &fb));
    assert!(same > 0.99 && opposite < 0.01, "overlap with itself {same}, turned around {opposite}");
    // The hard stretch: a bare wall stands at x = 20 on the +y side.
    let wall = cam(17.0, 1.35);
    let fw = footprint(&world, &wall);
    let (_, textureless, _) = measure(&world, (&wall, &fw), (&wall, &fw));
    assert!(textureless > 0.4, "facing the bare wall: {textureless} of the view is textureless");
    assert_eq!(kind_of(0.8, 40.0, 0.0, 0.0), PairKind::StrongTurn);
    assert_eq!(kind_of(0.2, 10.0, 0.9, 0.0), PairKind::LowOverlap);
    assert_eq!(kind_of(0.8, 10.0, 0.5, 0.0), PairKind::Textureless);
    assert_eq!(kind_of(0.8, 10.0, 0.1, 0.6), PairKind::Repetitive);
    assert_eq!(kind_of(0.8, 10.0, 0.1, 0.1), PairKind::Easy);

    // A scene with the built-in layout at a tiny size: every test pair has a kind.
    let dir = scratch("kinds");
    let cfg = SynthConfig { width: 64, height: 36, test_size: None, points: 10, ..SynthConfig::builtin() };
    let summary = synth::generate(&dir, &cfg, |_, _| {}).unwrap();
    let kinds = kinds::read(&dir).unwrap().expect("the scene writes pair_kinds.txt");
    let scene = Scene::open(&dir).unwrap();
    let [_, _, test] = pairs::scene_splits(&scene, 1);
    for p in &test.pairs {
        assert!(kinds.contains_key(&(p.image_a.clone(), p.image_b.clone())), "{} {} has no kind", p.image_a, p.image_b);
    }
    // The hard walk brings the hard surfaces and the strong turn, a minority of the pairs;
    // the pair rule's longer baselines bring low overlap; easy pairs are the largest kind.
    let count = |k: PairKind| summary.test_kinds.iter().find(|(kind, _)| *kind == k).map_or(0, |(_, n)| *n);
    let total: usize = summary.test_kinds.iter().map(|(_, n)| n).sum();
    eprintln!("test pairs by kind: {:?}", summary.test_kinds);
    let hard_walk = count(PairKind::Textureless) + count(PairKind::Repetitive) + count(PairKind::StrongTurn);
    assert!(hard_walk * 4 < total, "the hard walk's kinds are under a quarter: {:?}", summary.test_kinds);
    assert!(summary.test_kinds.iter().all(|(_, n)| *n <= count(PairKind::Easy)), "easy pairs are the largest kind: {:?}", summary.test_kinds);
    for k in [PairKind::Textureless, PairKind::Repetitive, PairKind::StrongTurn, PairKind::LowOverlap] {
        assert!(count(k) > 0, "no {k:?} pair: {:?}", summary.test_kinds);
    }
}

/// COLMAP models in, Cambridge scenes out: the reader against files COLMAP itself wrote
/// (tests/fixtures/colmap, made by scripts/make_colmap_fixture.py with pycolmap), and a
/// synthetic scene's true poses through a COLMAP model and back.
mod colmap_import {
    use super::{expect_input_error, scratch, tiny_scene};
    use crate::support::colmap_fixture_images;
    use rpnet_gpu::data::cambridge::{read_nvm_focals, Scene};
    use rpnet_gpu::data::colmap::{self, Camera, CameraModel, Image};
    use rpnet_gpu::data::import::{import, ImportConfig, Scale, TestSplit};
    use rpnet_gpu::data::pairs::scene_splits;
    use std::path::{Path, PathBuf};

    /// The distance between two rotations' quaternions, q and -q being one rotation (exact
    /// near zero, unlike the angle's arccos).
    fn quat_gap(a: glam::DQuat, b: glam::DQuat) -> f64 {
        (a - b).length().min((a + b).length())
    }

    fn fixture() -> PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/colmap")
    }

    fn config(model: &Path, images: &Path, out: &Path) -> ImportConfig {
        ImportConfig { model: model.into(), images: images.into(), out: out.into(), scale: Scale::MetresPerUnit(1.0), test: TestSplit::Fraction(0.25), link: false, sequence_length: None }
    }

    #[test]
    fn models_colmap_wrote_read_back_to_its_own_centres_in_both_formats() {
        let expected: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(fixture().join("expected.json")).unwrap()).unwrap();
        let text = colmap::read_model(&fixture().join("txt")).unwrap();
        let binary = colmap::read_model(&fixture().join("bin")).unwrap();
        assert_eq!((text.format, binary.format), ("text", "binary"));
        assert_eq!(text.cameras, binary.cameras);
        assert_eq!(text.points, expected["points"].as_u64().unwrap() as usize);
        assert_eq!(binary.points, text.points);
        let models: Vec<CameraModel> = text.cameras.values().map(|c| c.model).collect();
        assert_eq!(models, [CameraModel::SimplePinhole, CameraModel::Pinhole, CameraModel::SimpleRadial, CameraModel::Radial]);
        assert_eq!(text.cameras[&2].focal(), 51.0);
        assert_eq!(text.cameras[&7].distortion(), [0.01, -0.002]);
        for model in [&text, &binary] {
            assert_eq!(model.images.len(), 6);
            for want in expected["images"].as_array().unwrap() {
                let image = model.images.iter().find(|i| i.name == want["name"].as_str().unwrap()).unwrap();
                let pose = image.pose();
                let c: Vec<f64> = want["centre"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
                assert!((pose.centre - glam::DVec3::from_slice(&c)).length() < 1e-12, "{}: {} against COLMAP's {c:?}", image.name, pose.centre);
                let q: Vec<f64> = want["wxyz"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
                assert!(quat_gap(pose.rotation, glam::DQuat::from_xyzw(q[1], q[2], q[3], q[0])) < 1e-12, "{}", image.name);
                assert_eq!(image.camera_id, want["camera_id"].as_u64().unwrap() as u32);
            }
        }
    }

    #[test]
    fn a_synthetic_scene_through_a_colmap_model_comes_back_with_its_poses_and_pairs() {
        let original = Scene::open(tiny_scene()).unwrap();
        let dir = scratch("colmap-roundtrip");
        let focal = read_nvm_focals(&tiny_scene().join("reconstruction.nvm")).unwrap()["seq1/frame00001.png"];
        // The scene's true poses as COLMAP would store them, in units of half a metre.
        let cameras = [Camera { id: 3, model: CameraModel::SimplePinhole, width: 96, height: 64, params: vec![focal, 48.0, 32.0] }];
        let frames: Vec<_> = original.train.iter().chain(&original.test).collect();
        let images: Vec<Image> = frames
            .iter()
            .enumerate()
            .map(|(i, f)| Image { id: i as u32 + 1, rotation: f.pose.rotation, translation: f.pose.translation() * 2.0, camera_id: 3, name: f.image.clone(), source: (PathBuf::new(), 0) })
            .collect();
        let model = dir.join("sparse");
        colmap::write_model_txt(&model, &cameras, &images).unwrap();
        let test_seqs: Vec<String> = original.test.iter().map(|f| f.sequence.clone()).collect::<std::collections::BTreeSet<_>>().into_iter().collect();
        let (a, b) = (&frames[0], &frames[7]);
        let metres = (a.pose.centre - b.pose.centre).length();
        let cfg = ImportConfig { scale: Scale::FromPair(a.image.clone(), b.image.clone(), metres), test: TestSplit::Sequences(test_seqs), link: true, ..config(&model, tiny_scene(), &dir.join("scene")) };
        let summary = import(&cfg).unwrap();
        assert!((summary.metres_per_unit.unwrap() - 0.5).abs() < 1e-12, "{summary:?}");
        assert!(summary.warnings.is_empty(), "{:?}", summary.warnings);

        let back = Scene::open(&dir.join("scene")).unwrap();
        for (mine, theirs) in [(&back.train, &original.train), (&back.test, &original.test)] {
            assert_eq!(mine.len(), theirs.len());
            for (m, t) in mine.iter().zip(theirs) {
                assert_eq!((&m.image, &m.sequence), (&t.image, &t.sequence));
                assert!((m.pose.centre - t.pose.centre).length() < 1e-9, "{}: {} against {}", m.image, m.pose.centre, t.pose.centre);
                assert!(quat_gap(m.pose.rotation, t.pose.rotation) < 1e-9, "{}: {} against {}", m.image, m.pose.rotation, t.pose.rotation);
            }
        }
        for (mine, theirs) in scene_splits(&back, 1).iter().zip(scene_splits(&original, 1).iter()) {
            let names = |s: &rpnet_gpu::data::pairs::SplitPairs| s.pairs.iter().map(|p| (p.image_a.clone(), p.image_b.clone())).collect::<Vec<_>>();
            assert!(!mine.pairs.is_empty());
            assert_eq!(names(mine), names(theirs), "the same pair lists");
        }
        let focals = read_nvm_focals(&dir.join("scene/reconstruction.nvm")).unwrap();
        assert!((focals["seq1/frame00001.png"] - focal).abs() < 1e-6);
        // Linked, not copied: the frames are the scene's own files.
        assert!(dir.join("scene/seq1/frame00001.png").symlink_metadata().unwrap().file_type().is_symlink());
        // A second import into the same folder would mix two scenes.
        expect_input_error(import(&cfg), &dir.join("scene"), None, "already holds a scene");
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn a_fixture_model_imports_with_its_warnings_and_a_held_out_walk() {
        let dir = scratch("colmap-fixture");
        colmap_fixture_images(&dir.join("images"));
        let summary = import(&ImportConfig { scale: Scale::Unknown, ..config(&fixture().join("bin"), &dir.join("images"), &dir.join("scene")) }).unwrap();
        // Six images in three walks: a quarter held out is the last walk, whole.
        assert_eq!((summary.train_frames, summary.test_frames), (4, 2));
        assert_eq!(summary.sequences.iter().filter(|s| s.2).map(|s| s.0.as_str()).collect::<Vec<_>>(), ["walk3"]);
        let all = summary.warnings.join("\n");
        for w in ["COLMAP's units", "camera 3 (SIMPLE_RADIAL) has radial distortion", "camera 7 (RADIAL)", "fx 50.0 and fy 52.0 differ"] {
            assert!(all.contains(w), "no warning {w:?} in\n{all}");
        }
        assert!(!all.contains("shapes"), "{all}");
        // A training photo turned on its side: the import says training will refuse it.
        let turned = dir.join("turned");
        colmap_fixture_images(&turned);
        image::RgbImage::from_pixel(48, 64, image::Rgb([90, 120, 150])).save(turned.join("walk2/img1.png")).unwrap();
        let s = import(&ImportConfig { scale: Scale::Unknown, ..config(&fixture().join("bin"), &turned, &dir.join("turned-scene")) }).unwrap();
        let all = s.warnings.join("\n");
        assert!(all.contains("the training frames come in 2 shapes: ") && all.contains("3 of 64x48 (") && all.contains("1 of 48x64 (walk2/img1.png among them)") && all.contains("`train` needs one"), "{all}");
        let scene = Scene::open(&dir.join("scene")).unwrap();
        assert_eq!(scene.test.iter().map(|f| f.image.as_str()).collect::<Vec<_>>(), ["walk3/img4.png", "walk3/img5.png"]);
        assert!(!dir.join("scene/walk1/img0.png").symlink_metadata().unwrap().file_type().is_symlink(), "copied by default");
        // A flat folder cut into sequences of two, the last frames of one walk held out.
        let flat = dir.join("flat");
        let mut text = std::fs::read_to_string(fixture().join("txt/images.txt")).unwrap();
        for w in ["walk1/", "walk2/", "walk3/"] {
            text = text.replace(w, "");
        }
        std::fs::create_dir_all(&flat).unwrap();
        std::fs::write(flat.join("images.txt"), text).unwrap();
        for f in ["cameras.txt", "points3D.txt"] {
            std::fs::copy(fixture().join("txt").join(f), flat.join(f)).unwrap();
        }
        for i in 0..6 {
            std::fs::copy(dir.join("images/walk1/img0.png"), dir.join(format!("images/img{i}.png"))).unwrap();
        }
        let s = import(&ImportConfig { sequence_length: Some(2), ..config(&flat, &dir.join("images"), &dir.join("flat-scene")) }).unwrap();
        assert_eq!(s.sequences.iter().map(|s| (s.0.as_str(), s.1, s.2)).collect::<Vec<_>>(), [("seq1", 2, false), ("seq2", 2, false), ("seq3", 2, true)]);
        let s = import(&ImportConfig { test: TestSplit::Fraction(0.3), ..config(&flat, &dir.join("images"), &dir.join("one-walk")) }).unwrap();
        assert_eq!((s.train_frames, s.test_frames), (4, 2), "the last 2 of one sequence's 6");
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn bad_models_name_the_file_and_what_is_wrong() {
        let dir = scratch("colmap-bad");
        colmap_fixture_images(&dir.join("images"));
        let copy = |name: &str| -> PathBuf {
            let d = dir.join(name);
            std::fs::create_dir_all(&d).unwrap();
            for f in ["cameras.txt", "images.txt", "points3D.txt"] {
                std::fs::copy(fixture().join("txt").join(f), d.join(f)).unwrap();
            }
            d
        };
        let m = copy("missing");
        std::fs::remove_file(m.join("images.txt")).unwrap();
        expect_input_error(colmap::read_model(&m), &m.join("images.txt"), None, "cannot read");
        expect_input_error(colmap::read_model(&dir.join("images")), &dir.join("images"), None, "neither cameras.txt nor cameras.bin");

        // The fixture with one line of one file edited.
        let edited = |name: &str, file: &str, from: &str, to: &str| -> PathBuf {
            let m = copy(name);
            let text = std::fs::read_to_string(m.join(file)).unwrap();
            assert!(text.contains(from), "{file} has no {from:?}");
            std::fs::write(m.join(file), text.replace(from, to)).unwrap();
            m
        };
        let m = edited("opencv", "cameras.txt", "2 PINHOLE 64 48 50 52 32 24", "2 OPENCV 64 48 50 52 32 24 0 0 0 0");
        expect_input_error(colmap::read_model(&m), &m.join("cameras.txt"), Some(5), "camera model OPENCV is not supported");
        let m = edited("bogus", "cameras.txt", "PINHOLE 64 48 50 52", "BOGUS 64 48 50 52");
        expect_input_error(colmap::read_model(&m), &m.join("cameras.txt"), Some(5), "unknown camera model \"BOGUS\"");
        let m = edited("params", "cameras.txt", "1 SIMPLE_PINHOLE 64 48 50 32 24", "1 SIMPLE_PINHOLE 64 48 50 32");
        expect_input_error(colmap::read_model(&m), &m.join("cameras.txt"), Some(4), "SIMPLE_PINHOLE takes 3 parameters, found 2");
        let m = edited("nocamera", "images.txt", " 1 walk1/img0.png", " 9 walk1/img0.png");
        expect_input_error(colmap::read_model(&m), &m.join("images.txt"), Some(5), "names camera 9");

        // An image in the model but not in the folder: the model's line is named.
        std::fs::remove_file(dir.join("images/walk2/img3.png")).unwrap();
        let m = copy("absent");
        expect_input_error(import(&config(&m, &dir.join("images"), &dir.join("scene"))), &m.join("images.txt"), Some(11), "walk2/img3.png is registered in the model but not in");
        assert!(!dir.join("scene/dataset_train.txt").exists(), "nothing written");
        // In a binary model the image is named by its entry (the file has no lines).
        let bin = fixture().join("bin");
        expect_input_error(import(&config(&bin, &dir.join("images"), &dir.join("scene"))), &bin.join("images.bin"), None, "entry 4: image walk2/img3.png is registered");

        // A truncated binary file, and one whose count is absurd.
        let b = dir.join("truncated");
        std::fs::create_dir_all(&b).unwrap();
        for f in ["cameras.bin", "images.bin", "points3D.bin"] {
            std::fs::copy(fixture().join("bin").join(f), b.join(f)).unwrap();
        }
        let bytes = std::fs::read(b.join("images.bin")).unwrap();
        std::fs::write(b.join("images.bin"), &bytes[..bytes.len() - 30]).unwrap();
        expect_input_error(colmap::read_model(&b), &b.join("images.bin"), None, "truncated: it ends inside entry 6");
        let mut bytes = std::fs::read(fixture().join("bin/cameras.bin")).unwrap();
        bytes[..8].copy_from_slice(&u64::MAX.to_le_bytes());
        std::fs::write(b.join("cameras.bin"), &bytes).unwrap();
        expect_input_error(colmap::read_model(&b), &b.join("cameras.bin"), None, "entries, more than its");
        let _ = std::fs::remove_dir_all(&dir);
    }
}

/// A pose file rewritten in another world frame: X' = turn X + shift, each camera's
/// world-to-camera rotation R' = R turn^-1 (its views unchanged).
fn write_moved_pose_files(from: &Path, to: &Path, turn: glam::DQuat, shift: DVec3) {
    std::fs::create_dir_all(to).unwrap();
    let m = glam::DMat3::from_quat(turn);
    for file in ["dataset_train.txt", "dataset_test.txt"] {
        let mut text = String::from("Visual Landmark Dataset V1\nImageFile, Camera Position [X Y Z W P Q R]\n\n");
        for f in read_pose_file(&from.join(file)).unwrap() {
            let c = m * f.pose.centre + shift;
            let q = (f.pose.rotation * turn.inverse()).normalize();
            text += &format!("{} {:.6} {:.6} {:.6} {:.6} {:.6} {:.6} {:.6}\n", f.image, c.x, c.y, c.z, q.w, q.x, q.y, q.z);
        }
        std::fs::write(to.join(file), text).unwrap();
    }
}

fn frame_difference(a: &Path, b: &Path) -> f64 {
    let (a, b) = (image::open(a).unwrap().to_rgb8(), image::open(b).unwrap().to_rgb8());
    assert_eq!(a.dimensions(), b.dimensions());
    a.as_raw().iter().zip(b.as_raw()).map(|(x, y)| (*x as f64 - *y as f64).abs()).sum::<f64>() / a.as_raw().len() as f64
}

/// `synth --poses` finds the world's up from the cameras: ShopFacade's trajectories turned
/// into worlds whose up is another axis (and moved) render the frames of the original, to
/// within rounding of the written poses, and each render says which up it found; the
/// relative poses written are the originals'.
#[test]
fn a_pose_files_world_is_turned_upright_from_its_cameras() {
    let cfg = |poses: PathBuf| SynthConfig { width: 40, height: 24, points: 10, poses: Some(poses), ..Default::default() };
    let original = scratch("upright-original");
    let base = synth::generate(&original, &cfg(shop_facade()), |_, _| {}).unwrap();
    let (axis, off) = base.world_frame.expect("a world frame for pose files").nearest_axis();
    assert_eq!(axis, "+z", "ShopFacade's reconstruction is z-up");
    assert!(off < 2.0, "{off}");
    assert!(base.facades.bare.is_empty() && base.facades.least.as_ref().unwrap().0 > 0.1, "{:?}", base.facades);
    let frames: Vec<Frame> = read_pose_file(&original.join("dataset_test.txt")).unwrap();
    for (k, (turn, shift, expected_up)) in [
        (glam::DQuat::from_rotation_x(std::f64::consts::FRAC_PI_2), DVec3::new(3.0, -40.0, 2.5), "-y"),
        (glam::DQuat::from_axis_angle(DVec3::new(1.0, 0.3, 0.2).normalize(), 2.9), DVec3::new(-12.0, 5.0, 30.0), "-z"),
        (glam::DQuat::from_rotation_z(0.8), DVec3::new(100.0, 0.0, 0.0), "+z"),
    ]
    .into_iter()
    .enumerate()
    {
        let source = scratch(&format!("upright-source-{k}"));
        write_moved_pose_files(&shop_facade(), &source, turn, shift);
        let out = scratch(&format!("upright-render-{k}"));
        let summary = synth::generate(&out, &cfg(source), |_, _| {}).unwrap();
        let frame = summary.world_frame.unwrap();
        assert_eq!(frame.nearest_axis().0, expected_up, "turn {k}: up {:?}", frame.up);
        let worst = frames.iter().map(|f| (frame_difference(&original.join(&f.image), &out.join(&f.image)), &f.image)).fold((0.0, &frames[0].image), |a, b| if b.0 > a.0 { b } else { a });
        assert!(worst.0 < 1.0, "turn {k}: {} differs by {:.2} grey levels on average", worst.1, worst.0);
        // The pose file's own world is kept in what is written: the relative poses match.
        let moved = read_pose_file(&out.join("dataset_test.txt")).unwrap();
        let (t0, q0) = rpnet_gpu::geometry::relative_pose(&frames[0].pose, &frames[5].pose);
        let (t1, q1) = rpnet_gpu::geometry::relative_pose(&moved[0].pose, &moved[5].pose);
        assert!((t0 - t1).length() < 1e-4 && rotation_angle_deg(q0 * q1.inverse()) < 1e-3);
        assert!((moved[0].pose.centre - frames[0].pose.centre).length() > 1.0, "the written poses are in the turned world");
    }
    // Cameras rolled every which way hold no up direction: refused, naming the pose file.
    let rolled = scratch("upright-rolled");
    std::fs::create_dir_all(&rolled).unwrap();
    for file in ["dataset_train.txt", "dataset_test.txt"] {
        let mut text = String::from("Visual Landmark Dataset V1\nImageFile, Camera Position [X Y Z W P Q R]\n\n");
        for (i, f) in read_pose_file(&shop_facade().join(file)).unwrap().iter().enumerate() {
            let q = (glam::DQuat::from_rotation_z(i as f64 * 2.4) * f.pose.rotation).normalize();
            text += &format!("{} {} {} {} {} {} {} {}\n", f.image, f.pose.centre.x, f.pose.centre.y, f.pose.centre.z, q.w, q.x, q.y, q.z);
        }
        std::fs::write(rolled.join(file), text).unwrap();
    }
    let err = synth::generate(&scratch("upright-rolled-out"), &cfg(rolled.clone()), |_, _| {}).unwrap_err().to_string();
    assert!(err.contains("no up direction stands out") && err.contains("dataset_train.txt"), "{err}");
}

/// A render along pose files keeps each frame's name, whatever order the file lists them
/// in and however they are numbered, so a split naming frames points at their poses; a
/// frame listed twice is refused, naming both lines.
#[test]
fn a_render_along_pose_files_keeps_the_frame_names() {
    let source = scratch("names-source");
    std::fs::create_dir_all(&source).unwrap();
    let header = "Visual Landmark Dataset V1\nImageFile, Camera Position [X Y Z W P Q R]\n\n";
    let shop = read_pose_file(&shop_facade().join("dataset_train.txt")).unwrap();
    let line = |name: &str, f: &Frame| format!("{name} {} {} {} {} {} {} {}\n", f.pose.centre.x, f.pose.centre.y, f.pose.centre.z, f.pose.rotation.w, f.pose.rotation.x, f.pose.rotation.y, f.pose.rotation.z);
    // seq2's frames out of order and with gaps, as one real Cambridge scene lists them.
    let train = format!("{header}{}{}{}", line("seq2/frame00118.png", &shop[0]), line("seq2/frame00114.png", &shop[1]), line("seq2/frame00003.png", &shop[2]));
    std::fs::write(source.join("dataset_train.txt"), &train).unwrap();
    std::fs::write(source.join("dataset_test.txt"), format!("{header}{}", line("seq9/frame00007.png", &shop[3]))).unwrap();
    let out = scratch("names-out");
    let cfg = SynthConfig { width: 24, height: 16, points: 5, poses: Some(source.clone()), ..Default::default() };
    synth::generate(&out, &cfg, |_, _| {}).unwrap();
    let written = read_pose_file(&out.join("dataset_train.txt")).unwrap();
    for (name, k) in [("seq2/frame00118.png", 0), ("seq2/frame00114.png", 1), ("seq2/frame00003.png", 2)] {
        let f = written.iter().find(|f| f.image == name).unwrap_or_else(|| panic!("{name} not written"));
        assert!((f.pose.centre - shop[k].pose.centre).length() < 1e-5, "{name} has another frame's pose");
        assert!(out.join(name).exists(), "{name} not rendered");
    }
    assert!(out.join("seq9/frame00007.png").exists());
    std::fs::write(source.join("dataset_test.txt"), format!("{header}{}", line("seq2/frame00114.png", &shop[3]))).unwrap();
    let err = synth::generate(&scratch("names-twice"), &cfg, |_, _| {}).unwrap_err().to_string();
    assert!(err.contains("dataset_test.txt:4") && err.contains("listed again") && err.contains("dataset_train.txt:5"), "{err}");
}
