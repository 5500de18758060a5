//! `waymark calibrate --images DIR --board chessboard:COLSxROWS:SQUARE_M [--out FILE]`
//! (or `--board charuco:SQUARESxSQUARES:SQUARE_M:MARKER_M[:DICT]`): the camera's
//! intrinsics from photos of a printed chessboard or ChArUco board, written as the OpenCV
//! FileStorage YAML that `[localizer.camera] intrinsics` and `waymark detect --camera`
//! read (`waymark_backends::vision::calibrate`).
//!
//! Every PNG, JPEG, BMP or TIFF in DIR is used, in name order. The file is written
//! only after the calibration succeeded, atomically (an existing file is never left
//! half-written).

use std::io::Write as _;
use std::path::PathBuf;

use anyhow::{Context, bail};
use clap::Args;
use waymark_backends::vision::calibrate::{self, Board};
use waymark_backends::vision::{self, opencv::core::Mat};

/// Arguments of `waymark calibrate`.
#[derive(Args, Debug, Clone)]
pub struct CalibrateArgs {
    /// The folder of photos of the board (the whole board in each, from several angles
    /// and distances, filling different parts of the frame).
    #[arg(long, value_name = "DIR")]
    pub images: PathBuf,
    /// The board. A chessboard counts inner corners: `chessboard:9x6:0.025` is 9 × 6
    /// inner corners (10 × 7 squares) of 25 mm, the whole board in every photo. A
    /// ChArUco board counts squares, as its generators do: `charuco:7x5:0.04:0.03` is
    /// 7 × 5 squares of 40 mm with 30 mm markers of DICT_4X4_50 (another dictionary as a
    /// fifth field, e.g. `:DICT_5X5_100`); it may be partly out of the photo.
    #[arg(
        long,
        value_name = "chessboard:COLSxROWS:SQUARE_M | charuco:SXxSY:SQUARE_M:MARKER_M"
    )]
    pub board: String,
    /// Where to write the intrinsics.
    #[arg(long, default_value = "camera.yml")]
    pub out: PathBuf,
}

/// The images of `dir`, in name order.
pub fn images_in(dir: &std::path::Path) -> anyhow::Result<Vec<PathBuf>> {
    let entries = std::fs::read_dir(dir)
        .with_context(|| format!("cannot read the image folder {}", dir.display()))?;
    let mut paths: Vec<PathBuf> = entries
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            p.extension().and_then(|e| e.to_str()).is_some_and(|e| {
                matches!(
                    e.to_ascii_lowercase().as_str(),
                    "png" | "jpg" | "jpeg" | "bmp" | "tif" | "tiff"
                )
            })
        })
        .collect();
    paths.sort();
    if paths.is_empty() {
        bail!(
            "{} holds no PNG, JPEG, BMP or TIFF images of the board",
            dir.display()
        );
    }
    Ok(paths)
}

/// Calibrates from the folder (nothing is written).
pub fn calibrate_folder(args: &CalibrateArgs) -> anyhow::Result<calibrate::Calibration> {
    let board: Board = args.board.parse().map_err(anyhow::Error::msg)?;
    let mut images: Vec<(PathBuf, Mat)> = Vec::new();
    for path in images_in(&args.images)? {
        let image = vision::read_image(&path)?;
        images.push((path, image));
    }
    Ok(calibrate::calibrate(&images, &board)?)
}

/// Runs `waymark calibrate`.
pub fn run(args: &CalibrateArgs) -> anyhow::Result<()> {
    let c = calibrate_folder(args)?;
    crate::files::write_atomic(
        &args.out,
        calibrate::to_yaml(&c.intrinsics, c.rms_px).as_bytes(),
    )?;
    let k = c.intrinsics.camera_matrix;
    let mut out = std::io::stdout().lock();
    writeln!(
        out,
        "fx {:.2} px, fy {:.2} px, cx {:.2} px, cy {:.2} px; distortion {:?}",
        k[(0, 0)],
        k[(1, 1)],
        k[(0, 2)],
        k[(1, 2)],
        c.intrinsics
            .distortion
            .iter()
            .map(|v| (v * 1e4).round() / 1e4)
            .collect::<Vec<_>>()
    )?;
    writeln!(
        out,
        "RMS reprojection error {:.3} px over {} images ({} skipped){}",
        c.rms_px,
        c.used.len(),
        c.skipped.len(),
        if c.rms_px > 1.0 {
            ": above 1 px, retake blurred or moved images"
        } else {
            ""
        }
    )?;
    for (p, why) in &c.skipped {
        writeln!(out, "skipped {}: {why}", p.display())?;
    }
    writeln!(out, "wrote {}", args.out.display())?;
    Ok(())
}
