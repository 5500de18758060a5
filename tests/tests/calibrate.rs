//! `waymark calibrate` on a folder of rendered chessboard photos of a known camera: the
//! intrinsics come back within 1 % in focal length and 1 px in principal point, the file
//! is what the camera backend reads, and bad folders are refused without writing.

use std::path::Path;

use waymark::calibrate_cmd::{CalibrateArgs, run};
use waymark_backends::sim::camera::render_chessboard;
use waymark_backends::vision::Intrinsics;
use waymark_backends::vision::calibrate::Board;
use waymark_backends::vision::opencv::{core::Vector, imgcodecs};
use waymark_maps::pose::Pose3;

type R = Result<(), Box<dyn std::error::Error>>;

/// Photos of a 9 × 6 board of 4 cm squares from 0.6 to 1.1 m, turned up to 35°.
fn photograph(dir: &Path, truth: &Intrinsics, n: usize) -> R {
    photograph_board(
        dir,
        truth,
        n,
        &Board {
            cols: 9,
            rows: 6,
            square_m: 0.04,
            charuco: None,
        },
    )
}

/// Photos of `board` (9 × 6 inner corners of 4 cm), as [`photograph`].
fn photograph_board(dir: &Path, truth: &Intrinsics, n: usize, board: &Board) -> R {
    let views = [
        (0.0, 0.0, 0.8),
        (25.0, 0.0, 0.9),
        (-25.0, 0.0, 0.9),
        (0.0, 30.0, 0.8),
        (0.0, -30.0, 0.8),
        (20.0, 20.0, 1.0),
        (-20.0, -25.0, 0.7),
        (15.0, -35.0, 1.1),
        (-30.0, 15.0, 0.9),
        (10.0, 10.0, 0.6),
    ];
    for (i, &(ax, ay, d)) in views.iter().take(n).enumerate() {
        let rot = nalgebra::UnitQuaternion::from_euler_angles(
            f64::to_radians(ax),
            f64::to_radians(ay),
            0.02 * i as f64,
        );
        let centre = nalgebra::Vector3::new(0.16, 0.10, 0.0);
        let t = nalgebra::Vector3::new(0.03 * (i as f64 % 3.0 - 1.0), 0.0, d) - rot * centre;
        let img = render_chessboard(board, &Pose3::from_parts(t.into(), rot), truth, 1280, 720)?;
        let path = dir.join(format!("board-{i:02}.png"));
        imgcodecs::imwrite(path.to_str().ok_or("path")?, &img, &Vector::new())?;
    }
    Ok(())
}

#[test]
fn a_folder_of_board_photos_gives_back_the_known_camera() -> R {
    let dir = tempfile::tempdir()?;
    let truth = Intrinsics::pinhole(930.0, 930.0, 639.5, 359.5);
    photograph(dir.path(), &truth, 10)?;
    let out = dir.path().join("camera.yml");
    run(&CalibrateArgs {
        images: dir.path().to_path_buf(),
        board: "chessboard:9x6:0.04".into(),
        out: out.clone(),
    })?;
    let got = Intrinsics::read(&out)?;
    let k = got.camera_matrix;
    println!("{k}");
    assert!((k[(0, 0)] / 930.0 - 1.0).abs() < 0.01, "fx {}", k[(0, 0)]);
    assert!((k[(1, 1)] / 930.0 - 1.0).abs() < 0.01, "fy {}", k[(1, 1)]);
    assert!((k[(0, 2)] - 639.5).abs() < 1.0, "cx {}", k[(0, 2)]);
    assert!((k[(1, 2)] - 359.5).abs() < 1.0, "cy {}", k[(1, 2)]);
    assert_eq!(got.image_size, Some((1280, 720)));
    Ok(())
}

#[test]
fn a_folder_of_charuco_photos_gives_back_the_known_camera() -> R {
    let dir = tempfile::tempdir()?;
    let truth = Intrinsics::pinhole(930.0, 930.0, 639.5, 359.5);
    let spec = "charuco:10x7:0.04:0.03:DICT_4X4_50";
    photograph_board(dir.path(), &truth, 10, &spec.parse()?)?;
    let out = dir.path().join("camera.yml");
    run(&CalibrateArgs {
        images: dir.path().to_path_buf(),
        board: spec.into(),
        out: out.clone(),
    })?;
    let k = Intrinsics::read(&out)?.camera_matrix;
    println!("{k}");
    assert!((k[(0, 0)] / 930.0 - 1.0).abs() < 0.01, "fx {}", k[(0, 0)]);
    assert!((k[(1, 1)] / 930.0 - 1.0).abs() < 0.01, "fy {}", k[(1, 1)]);
    assert!((k[(0, 2)] - 639.5).abs() < 1.0, "cx {}", k[(0, 2)]);
    assert!((k[(1, 2)] - 359.5).abs() < 1.0, "cy {}", k[(1, 2)]);
    Ok(())
}

#[test]
fn too_few_boards_an_empty_folder_and_a_bad_board_are_refused_and_nothing_is_written() -> R {
    let dir = tempfile::tempdir()?;
    let truth = Intrinsics::pinhole(930.0, 930.0, 639.5, 359.5);
    let out = dir.path().join("out").join("camera.yml");
    let args = |board: &str| CalibrateArgs {
        images: dir.path().to_path_buf(),
        board: board.into(),
        out: out.clone(),
    };
    let err = format!("{:#}", run(&args("chessboard:9x6:0.04")).unwrap_err());
    assert!(err.contains("no PNG, JPEG"), "{err}");
    photograph(dir.path(), &truth, 3)?;
    std::fs::write(dir.path().join("notes.txt"), "not an image")?;
    // A photo without the board (a grey wall): named in the error.
    let wall = waymark_backends::vision::opencv::core::Mat::new_rows_cols_with_default(
        720,
        1280,
        waymark_backends::vision::opencv::core::CV_8UC1,
        waymark_backends::vision::opencv::core::Scalar::all(120.0),
    )?;
    let wall_path = dir.path().join("wall.png");
    imgcodecs::imwrite(wall_path.to_str().ok_or("path")?, &wall, &Vector::new())?;
    let err = format!("{:#}", run(&args("chessboard:9x6:0.04")).unwrap_err());
    assert!(err.contains("found in 3 of 4 images; at least 5"), "{err}");
    assert!(err.contains("wall.png"), "{err}");
    let err = format!("{:#}", run(&args("checkers:9x6")).unwrap_err());
    assert!(err.contains("chessboard:COLSxROWS:SQUARE_M"), "{err}");
    assert!(!out.exists());
    Ok(())
}
