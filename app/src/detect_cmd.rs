//! `waymark detect IMAGE --camera INTRINSICS.yml`: ArUco markers and their poses in one
//! image, through the same [`Detector`] the localizer uses.
//!
//! With `--json`, one JSON object per marker and line: `id`, `corners` (4 × `[x, y]`
//! pixels, ArUco order), `rvec` (Rodrigues, radians), `tvec` (metres, camera frame),
//! `reprojection_error_px` and `side_px`. Without, a short table.

use std::io::Write as _;
use std::path::PathBuf;

use anyhow::Context;
use clap::Args;
use waymark_backends::vision::{self, Detection, Detector, DetectorConfig, Dictionary, Intrinsics};

/// Arguments of `waymark detect`.
#[derive(Args, Debug, Clone)]
pub struct DetectArgs {
    /// The image (PNG, JPEG … anything OpenCV reads).
    pub image: PathBuf,
    /// The camera's intrinsics: OpenCV FileStorage (YAML or XML) with `camera_matrix`
    /// and `distortion_coefficients`.
    #[arg(long)]
    pub camera: PathBuf,
    /// The ArUco dictionary, as OpenCV names it, with or without `DICT_`
    /// (`4X4_50`, `ARUCO_ORIGINAL`, `APRILTAG_36h11` …).
    #[arg(long, default_value = "DICT_4X4_50")]
    pub dictionary: String,
    /// Side of the black square, metres.
    #[arg(long)]
    pub marker_length: f64,
    /// One JSON object per marker and line instead of the table.
    #[arg(long)]
    pub json: bool,
}

/// Runs `waymark detect`.
pub fn run(args: &DetectArgs) -> anyhow::Result<()> {
    let found = detect_file(args)?;
    let mut out = String::new();
    if args.json {
        for d in &found {
            out.push_str(&serde_json::to_string(&json(d))?);
            out.push('\n');
        }
    } else {
        out.push_str(&table(&found));
    }
    write!(std::io::stdout().lock(), "{out}")?;
    Ok(())
}

/// Loads the inputs and detects.
pub fn detect_file(args: &DetectArgs) -> anyhow::Result<Vec<Detection>> {
    let dictionary: Dictionary = args.dictionary.parse()?;
    let intrinsics = Intrinsics::read(&args.camera)?;
    let image = vision::read_image(&args.image)?;
    let config = DetectorConfig::new(dictionary, args.marker_length);
    let mut detector = Detector::new(config, &intrinsics)?;
    detector
        .detect(&image)
        .with_context(|| format!("detecting markers in {}", args.image.display()))
}

fn json(d: &Detection) -> serde_json::Value {
    serde_json::json!({
        "id": d.aruco_id,
        "corners": d.corners,
        "rvec": d.rvec,
        "tvec": d.tvec,
        "reprojection_error_px": d.reprojection_error_px,
        "side_px": d.side_px,
    })
}

fn table(found: &[Detection]) -> String {
    if found.is_empty() {
        return "no markers found\n".into();
    }
    let mut s = format!(
        "{:>6}  {:>16}  {:>8}  {:>26}  {:>8}\n",
        "id", "centre px", "side px", "tvec m (x, y, z)", "reproj"
    );
    for d in found {
        let cx = d.corners.iter().map(|c| c[0]).sum::<f64>() / 4.0;
        let cy = d.corners.iter().map(|c| c[1]).sum::<f64>() / 4.0;
        s.push_str(&format!(
            "{:>6}  {:>16}  {:>8.1}  {:>26}  {:>6.2}px\n",
            d.aruco_id,
            format!("({cx:.1}, {cy:.1})"),
            d.side_px,
            format!("({:.3}, {:.3}, {:.3})", d.tvec[0], d.tvec[1], d.tvec[2]),
            d.reprojection_error_px,
        ));
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    fn data(rel: &str) -> Option<PathBuf> {
        let p = Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../../shared/data/aruco")
            .join(rel);
        if p.exists() {
            Some(p)
        } else {
            eprintln!("skipping: {} is absent", p.display());
            None
        }
    }

    #[test]
    fn detects_the_sample_image_as_json_lines() {
        let (Some(image), Some(camera)) =
            (data("single/image-test.png"), data("single/intrinsics.yml"))
        else {
            return;
        };
        let args = DetectArgs {
            image,
            camera,
            dictionary: "aruco_original".into(),
            marker_length: 0.04,
            json: true,
        };
        let found = detect_file(&args).unwrap();
        assert!(found.len() >= 6, "{found:?}");
        let line = serde_json::to_string(&json(&found[0])).unwrap();
        let v: serde_json::Value = serde_json::from_str(&line).unwrap();
        assert_eq!(v["corners"].as_array().unwrap().len(), 4);
        assert_eq!(v["tvec"].as_array().unwrap().len(), 3);
        assert!(table(&found).lines().count() == found.len() + 1);
    }

    #[test]
    fn missing_or_bad_inputs_are_clear_errors() {
        let dir = tempfile::tempdir().unwrap();
        let camera = dir.path().join("camera.yml");
        let args = DetectArgs {
            image: dir.path().join("missing.png"),
            camera: camera.clone(),
            dictionary: "4x4_50".into(),
            marker_length: 0.2,
            json: false,
        };
        let err = format!("{:#}", detect_file(&args).unwrap_err());
        assert!(err.contains("camera.yml"), "{err}");

        std::fs::write(
            &camera,
            "%YAML:1.0\ncamera_matrix: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   data: [ 1., 0., 2., 0., 1., 3., 0., 0., 1. ]\ndistortion_coefficients: !!opencv-matrix\n   rows: 1\n   cols: 5\n   dt: d\n   data: [ 0., 0., 0., 0., 0. ]\n",
        )
        .unwrap();
        let err = format!("{:#}", detect_file(&args).unwrap_err());
        assert!(err.contains("missing.png"), "{err}");

        let not_png = dir.path().join("notes.png");
        std::fs::write(&not_png, "hello").unwrap();
        let err = format!(
            "{:#}",
            detect_file(&DetectArgs {
                image: not_png,
                ..args.clone()
            })
            .unwrap_err()
        );
        assert!(err.contains("notes.png"), "{err}");

        let err = format!(
            "{:#}",
            detect_file(&DetectArgs {
                dictionary: "5x5_7".into(),
                ..args
            })
            .unwrap_err()
        );
        assert!(err.contains("DICT_4X4_50"), "{err}");
    }
}
