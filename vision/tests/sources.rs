//! Frame sources: recorded directories (PNG/PGM, timestamps, corrupt files) and rendered
//! frames, each feeding the detector.

use std::path::PathBuf;

use nalgebra::Vector3;
use tag_render::{Lighting, RenderConfig, RenderedSource, Renderer, facing_camera};
use vision::{
    DetectorConfig, DirectorySource, Frame, FrameError, FrameSource, Intrinsics, TagDetector,
    family::TAG36H11, pnm, source::write_png,
};

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("hrc-vision-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn renderer() -> Renderer {
    Renderer::new(
        Intrinsics::default(),
        RenderConfig::default(),
        &TAG36H11,
        0,
        0.08,
        4,
    )
    .unwrap()
}

fn pose(k: usize) -> nalgebra::Isometry3<f64> {
    facing_camera(&Vector3::new(0.03 * k as f64, 0.0, 0.7), 0.2, 0.3, 0.1)
}

#[test]
fn a_recorded_directory_feeds_the_detector_and_skips_a_corrupt_frame() {
    let dir = scratch("dir");
    let mut r = renderer();
    let mut f = Frame::default();
    let mut csv = String::from("file,capture_ns\n");
    for k in 0..4 {
        r.render(Some(&pose(k)), &Lighting::default(), &mut f);
        let name = if k == 2 {
            let name = format!("frame{k:03}.pgm");
            let mut out = std::fs::File::create(dir.join(&name)).unwrap();
            pnm::write_pgm(&mut out, f.width, f.height, &f.data).unwrap();
            name
        } else {
            let name = format!("frame{k:03}.png");
            write_png(&dir.join(&name), &f).unwrap();
            name
        };
        csv.push_str(&format!(
            "{name},{}\n",
            1_000_000_000 + k as u64 * 33_333_333
        ));
    }
    // A truncated PNG between good frames, and a file that is no frame at all.
    let good = std::fs::read(dir.join("frame001.png")).unwrap();
    std::fs::write(dir.join("frame001b.png"), &good[..good.len() / 3]).unwrap();
    csv.push_str("frame001b.png,1016666666\n");
    std::fs::write(dir.join("notes.txt"), "not a frame").unwrap();
    std::fs::write(dir.join("timestamps.csv"), csv).unwrap();

    let mut src = DirectorySource::open(&dir, 30.0).unwrap();
    assert_eq!(src.len(), 5);
    let mut det = TagDetector::new(DetectorConfig::default(), Intrinsics::default()).unwrap();
    let (mut stamps, mut skipped) = (Vec::new(), 0);
    loop {
        match src.next_frame(&mut f) {
            Ok(true) => {
                let obs = det.detect(&f).expect("a recorded tag");
                assert!(obs.pose.translation.z > 0.6 && obs.pose.translation.z < 0.8);
                stamps.push(f.capture_ns);
            }
            Ok(false) => break,
            Err(e) if e.is_skippable() => {
                assert!(e.to_string().contains("frame001b.png"), "{e}");
                det.count_bad_frame();
                skipped += 1;
            }
            Err(e) => panic!("{e}"),
        }
    }
    assert_eq!(skipped, 1);
    assert_eq!(
        stamps,
        vec![1_000_000_000, 1_033_333_333, 1_066_666_666, 1_099_999_999]
    );
    let c = det.counters();
    assert_eq!((c.frames, c.observations, c.bad_frames), (5, 4, 1));
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn timestamps_from_stems_or_rate_and_colour_pngs() {
    let dir = scratch("stems");
    let mut f = Frame::new(4, 2);
    f.data = vec![0, 50, 100, 150, 200, 250, 255, 10];
    write_png(&dir.join("2000.png"), &f).unwrap();
    // An RGB frame: luma = 0.299 R + 0.587 G + 0.114 B.
    let file = std::fs::File::create(dir.join("1000.png")).unwrap();
    let mut enc = png::Encoder::new(file, 2, 1);
    enc.set_color(png::ColorType::Rgb);
    enc.set_depth(png::BitDepth::Eight);
    let mut w = enc.write_header().unwrap();
    w.write_image_data(&[255, 0, 0, 0, 0, 255]).unwrap();
    w.finish().unwrap();
    let mut src = DirectorySource::open(&dir, 30.0).unwrap();
    assert!(src.next_frame(&mut f).unwrap());
    assert_eq!((f.capture_ns, f.width, f.height), (1000, 2, 1));
    assert_eq!(f.data, vec![76, 29]);
    assert!(src.next_frame(&mut f).unwrap());
    assert_eq!((f.capture_ns, f.width, f.data[5]), (2000, 4, 250));
    assert!(!src.next_frame(&mut f).unwrap());

    std::fs::rename(dir.join("2000.png"), dir.join("b.png")).unwrap();
    let mut src = DirectorySource::open(&dir, 20.0).unwrap();
    src.next_frame(&mut f).unwrap();
    src.next_frame(&mut f).unwrap();
    assert_eq!(f.capture_ns, 50_000_000, "second frame at 1/20 s");
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn bad_directories_say_what_is_wrong() {
    let dir = scratch("bad");
    let e = DirectorySource::open(&dir, 30.0).unwrap_err();
    assert!(matches!(e, FrameError::Config(_)) && e.to_string().contains("no .png or .pgm"));
    write_png(&dir.join("a.png"), &Frame::new(2, 2)).unwrap();
    std::fs::write(dir.join("timestamps.csv"), "file,capture_ns\na.png,12x\n").unwrap();
    let e = DirectorySource::open(&dir, 30.0).unwrap_err().to_string();
    assert!(e.contains("timestamps.csv:2"), "{e}");
    std::fs::write(dir.join("timestamps.csv"), "other.png,5\n").unwrap();
    let e = DirectorySource::open(&dir, 30.0).unwrap_err().to_string();
    assert!(e.contains("no line for a.png"), "{e}");
    let e = DirectorySource::open(&dir.join("missing"), 30.0).unwrap_err();
    assert!(matches!(e, FrameError::Io { .. }));
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn rendered_source_paces_frames_and_shows_the_pose() {
    let mut src = RenderedSource::new(renderer(), 30.0, Some(3), |t| (t < 0.05).then(|| pose(1)));
    let mut det = TagDetector::new(DetectorConfig::default(), Intrinsics::default()).unwrap();
    let mut f = Frame::default();
    let mut got = Vec::new();
    while src.next_frame(&mut f).unwrap() {
        got.push((f.seq, f.capture_ns, det.detect(&f).is_ok()));
    }
    assert_eq!(
        got,
        vec![(0, 0, true), (1, 33_333_333, true), (2, 66_666_667, false)]
    );
}
