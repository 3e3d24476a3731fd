//! The detector on rendered frames (issue 6's evidence): detection rate, position error,
//! corner convention, and rejections that are counted instead of turned into observations.

use nalgebra::{Isometry3, Vector2, Vector3};
use tag_render::{Lighting, RenderConfig, Renderer, facing_camera};
use vision::{
    DetectorConfig, Frame, Intrinsics, Rejection, TagDetector,
    detect::APRILTAG_PIXEL_OFFSET,
    family::{TAG25H9, TAG36H11},
    pose::{reproject, square_model},
};

/// A deterministic sequence in [0, 1) (splitmix64).
struct Seq(u64);
impl Seq {
    fn next(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        (z ^ (z >> 31)) as f64 / u64::MAX as f64
    }
    fn range(&mut self, a: f64, b: f64) -> f64 {
        a + (b - a) * self.next()
    }
}

/// A tag pose at distance `d` and tilt `tilt`, somewhere in the image where the whole tag fits.
fn random_pose(s: &mut Seq, cam: &Intrinsics, d: f64, tilt: f64) -> Isometry3<f64> {
    // Keep the tag's centre within the middle 70 % of the image.
    let u = s.range(0.15, 0.85) * cam.width as f64;
    let v = s.range(0.15, 0.85) * cam.height as f64;
    let ray = Vector3::new((u - cam.cx) / cam.fx, (v - cam.cy) / cam.fy, 1.0).normalize();
    facing_camera(
        &(ray * d),
        tilt,
        s.range(0.0, std::f64::consts::TAU),
        s.range(-std::f64::consts::PI, std::f64::consts::PI),
    )
}

fn percentile(v: &mut [f64], p: f64) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    v[((v.len() - 1) as f64 * p).round() as usize]
}

#[test]
fn detection_rate_and_position_error_over_distance_and_tilt() {
    let cam = Intrinsics::default();
    let mut r = Renderer::new(cam, RenderConfig::default(), &TAG36H11, 0, 0.08, 7).unwrap();
    let mut det = TagDetector::new(DetectorConfig::default(), cam).unwrap();
    let mut s = Seq(42);
    let mut frame = Frame::default();
    let mut errors = Vec::new();
    let (mut n, mut found) = (0, 0);
    for di in 0..11 {
        let d = 0.5 + 0.1 * di as f64;
        for ti in 0..7 {
            let tilt = (10.0 * ti as f64).to_radians();
            for k in 0..6 {
                let pose = random_pose(&mut s, &cam, d, tilt);
                let light = Lighting::vary(r.config(), (di * 7 + ti) as f64 * 0.37 + k as f64);
                r.render(Some(&pose), &light, &mut frame);
                n += 1;
                if let Ok(obs) = det.detect(&frame) {
                    found += 1;
                    errors.push((obs.pose.translation - pose.translation.vector).norm());
                } else {
                    eprintln!("missed d={d:.1} tilt={:.0}", tilt.to_degrees());
                }
            }
        }
    }
    let rate = found as f64 / n as f64;
    let med = percentile(&mut errors, 0.5);
    let p99 = percentile(&mut errors, 0.99);
    eprintln!(
        "rate {rate:.4} ({found}/{n}), median {:.2} mm, p99 {:.2} mm",
        med * 1e3,
        p99 * 1e3
    );
    assert!(rate >= 0.99, "detection rate {rate}");
    assert!(med <= 0.005, "median position error {med}");
    assert!(p99 <= 0.015, "p99 position error {p99}");
    assert_eq!(det.counters().observations, found);
    assert_eq!(det.counters().frames, n);
}

#[test]
fn corners_follow_the_apriltag_half_pixel_convention() {
    let cam = Intrinsics::default();
    let cfg = RenderConfig {
        noise_sigma: 0.0,
        blur_sigma_px: 0.0,
        supersample: 6,
        ..RenderConfig::default()
    };
    let mut r = Renderer::new(cam, cfg, &TAG36H11, 0, 0.08, 1).unwrap();
    let mut det = TagDetector::new(DetectorConfig::default(), cam).unwrap();
    let mut s = Seq(3);
    let mut frame = Frame::default();
    let (mut ours, mut unshifted, mut doubled) = (0.0, 0.0, 0.0);
    let mut count = 0;
    for _ in 0..20 {
        let (d, tilt) = (s.range(0.4, 0.8), s.range(0.0, 0.6));
        let pose = random_pose(&mut s, &cam, d, tilt);
        r.render(Some(&pose), &Lighting::default(), &mut frame);
        let obs = det.detect(&frame).expect("clean close-up tag");
        let truth = reproject(
            &square_model(0.08),
            &vision::PlanarPose {
                rotation: pose.rotation,
                translation: pose.translation.vector,
                rms_px: 0.0,
            },
            &cam,
        );
        for (c, t) in obs.corners_px.iter().zip(truth) {
            let t = t.unwrap();
            let raw = c + Vector2::repeat(APRILTAG_PIXEL_OFFSET);
            ours += (c - t).norm();
            unshifted += (raw - t).norm();
            doubled += (c - Vector2::repeat(0.5) - t).norm();
            count += 1;
        }
    }
    let (ours, unshifted, doubled) = (
        ours / count as f64,
        unshifted / count as f64,
        doubled / count as f64,
    );
    eprintln!(
        "mean corner error: ours {ours:.3} px, unshifted {unshifted:.3} px, shifted twice {doubled:.3} px"
    );
    assert!(ours < 0.2, "{ours}");
    assert!(unshifted > ours + 0.4 && doubled > ours + 0.4);
}

#[test]
fn wrong_family_wrong_id_no_tag_and_bad_frames_are_counted_not_observed() {
    let cam = Intrinsics::default();
    let cfg = DetectorConfig {
        other_families: vec!["tag25h9".into()],
        ..DetectorConfig::default()
    };
    let mut det = TagDetector::new(cfg, cam).unwrap();
    let pose = facing_camera(&Vector3::new(0.02, 0.01, 0.6), 0.3, 0.5, 0.2);
    let mut frame = Frame::default();
    let light = Lighting::default();

    let mut other = Renderer::new(cam, RenderConfig::default(), &TAG25H9, 3, 0.08, 2).unwrap();
    other.render(Some(&pose), &light, &mut frame);
    assert_eq!(det.detect(&frame), Err(Rejection::WrongFamily("tag25h9")));

    let mut id5 = Renderer::new(cam, RenderConfig::default(), &TAG36H11, 5, 0.08, 2).unwrap();
    id5.render(Some(&pose), &light, &mut frame);
    assert_eq!(det.detect(&frame), Err(Rejection::WrongId(5)));

    id5.render(None, &light, &mut frame);
    assert_eq!(det.detect(&frame), Err(Rejection::NoTag));

    let small = Frame::new(320, 240);
    assert!(matches!(det.detect(&small), Err(Rejection::BadFrame(_))));
    let mut broken = Frame::new(640, 480);
    broken.data.truncate(1000);
    assert!(matches!(det.detect(&broken), Err(Rejection::BadFrame(_))));

    // A corner set that cannot be a tag never becomes an observation.
    let sq = |pts: [(f64, f64); 4]| pts.map(|(x, y)| Vector2::new(x, y));
    let bow_tie = sq([
        (300.0, 300.0),
        (340.0, 260.0),
        (340.0, 300.0),
        (300.0, 260.0),
    ]);
    let tiny = sq([
        (300.0, 300.0),
        (302.0, 300.0),
        (302.0, 298.0),
        (300.0, 298.0),
    ]);
    let line = sq([
        (300.0, 300.0),
        (320.0, 300.0),
        (340.0, 300.0),
        (360.0, 300.0),
    ]);
    let outside = sq([(-30.0, 300.0), (10.0, 300.0), (10.0, 260.0), (-30.0, 260.0)]);
    let nan = sq([
        (f64::NAN, 300.0),
        (340.0, 300.0),
        (340.0, 260.0),
        (300.0, 260.0),
    ]);
    for c in [bow_tie, tiny, line, outside, nan] {
        assert!(
            matches!(det.observation(c, 50.0, 0), Err(Rejection::Degenerate(_))),
            "{c:?}"
        );
    }

    // The right tag still comes through, and every outcome was counted once.
    let mut ours = Renderer::new(cam, RenderConfig::default(), &TAG36H11, 0, 0.08, 2).unwrap();
    ours.render(Some(&pose), &light, &mut frame);
    let obs = det.detect(&frame).unwrap();
    assert!((obs.pose.translation - pose.translation.vector).norm() < 0.005);
    let c = *det.counters();
    assert_eq!(
        (
            c.frames,
            c.observations,
            c.wrong_family,
            c.wrong_id,
            c.no_tag,
            c.bad_frames
        ),
        (6, 1, 1, 1, 1, 2)
    );

    // Without the other family in the detector, a tag25h9 is simply no tag.
    let mut plain = TagDetector::new(DetectorConfig::default(), cam).unwrap();
    other.render(Some(&pose), &light, &mut frame);
    assert_eq!(plain.detect(&frame), Err(Rejection::NoTag));
}

#[test]
fn distorted_lens_is_undistorted_before_the_pose() {
    let cam = Intrinsics {
        distortion: [-0.12, 0.06, 0.001, -0.0015, -0.01],
        ..Intrinsics::default()
    };
    let mut r = Renderer::new(cam, RenderConfig::default(), &TAG36H11, 0, 0.08, 9).unwrap();
    let mut det = TagDetector::new(DetectorConfig::default(), cam).unwrap();
    let mut ignorant = TagDetector::new(
        DetectorConfig::default(),
        Intrinsics {
            distortion: [0.0; 5],
            ..cam
        },
    )
    .unwrap();
    let mut s = Seq(11);
    let mut frame = Frame::default();
    let (mut err, mut err_ignorant) = (Vec::new(), Vec::new());
    for _ in 0..30 {
        let (d, tilt) = (s.range(0.5, 1.2), s.range(0.0, 0.8));
        let pose = random_pose(&mut s, &cam, d, tilt);
        r.render(Some(&pose), &Lighting::default(), &mut frame);
        let truth = pose.translation.vector;
        err.push((det.detect(&frame).unwrap().pose.translation - truth).norm());
        if let Ok(o) = ignorant.detect(&frame) {
            err_ignorant.push((o.pose.translation - truth).norm());
        }
    }
    let med = percentile(&mut err, 0.5);
    let med_ign = percentile(&mut err_ignorant, 0.5);
    eprintln!(
        "distorted lens: median {:.2} mm, ignoring distortion {:.2} mm",
        med * 1e3,
        med_ign * 1e3
    );
    assert!(med < 0.005);
    assert!(med_ign > 2.0 * med);
}

#[test]
fn every_wanted_tag_of_a_frame_is_found_by_its_id() {
    // Two tags of the person (ids 0 and 3) and a stranger (7) in one frame.
    let cam = Intrinsics::default();
    let mut r = Renderer::new(cam, RenderConfig::default(), &TAG36H11, 0, 0.08, 4).unwrap();
    r.add_tag(&TAG36H11, 3).unwrap();
    r.add_tag(&TAG36H11, 7).unwrap();
    assert!(r.add_tag(&TAG25H9, 1).is_err(), "one family per renderer");
    let mut det = TagDetector::new(DetectorConfig::default(), cam).unwrap();
    let at = |x: f64, y: f64| facing_camera(&Vector3::new(x, y, 0.8), 0.2, 0.5, 0.1);
    let tags = [
        (0, at(-0.15, 0.0)),
        (3, at(0.12, 0.05)),
        (7, at(0.0, -0.12)),
    ];
    let mut frame = Frame::default();
    r.render_tags(&tags, &Lighting::vary(r.config(), 0.3), &mut frame);
    let mut found = Vec::new();
    det.detect_ids(&frame, &[3, 0], &mut found).unwrap();
    let ids: Vec<u32> = found.iter().map(|(i, _)| *i).collect();
    assert_eq!(ids, [3, 0], "in the order asked, the stranger left out");
    for (id, obs) in &found {
        let truth = tags.iter().find(|(i, _)| i == id).unwrap().1;
        let e = (obs.pose.translation - truth.translation.vector).norm();
        assert!(e < 0.01, "tag {id}: {e} m off");
    }
    assert_eq!(det.counters().observations, 2);
    // The single-tag call still finds its own (tag_id 0) among the others.
    let one = det.detect(&frame).unwrap();
    assert!((one.pose.translation - tags[0].1.translation.vector).norm() < 0.01);
    // None of the wanted ids there: the frame is a rejection naming a stranger.
    det.detect_ids(&frame, &[11], &mut found).unwrap_err();
    assert!(found.is_empty());
}
