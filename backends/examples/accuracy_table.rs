//! The accuracy table of the issue (and `docs/accuracy.md`): a 20 cm marker rendered at
//! 1920×1080 from 1 to 8 m and 0°, 30°, 55°, detected by the real detector, raw and
//! after the tracker's Kalman filter; once with the camera level with the face, once
//! 0.8 m below it (a helmet under a cuboid at 2.5 m).
//!
//! `WAYMARK_ACCURACY_DRAWS=20 cargo run --release -p waymark-backends --features opencv --example accuracy_table`

use waymark_backends::sim::camera::{AccuracyConfig, accuracy_table, format_accuracy_table};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let draws = std::env::var("WAYMARK_ACCURACY_DRAWS")
        .ok()
        .and_then(|d| d.parse().ok())
        .unwrap_or(10);
    for below in [0.0, 0.8] {
        let cfg = AccuracyConfig {
            draws,
            camera_below_m: below,
            ..AccuracyConfig::default()
        };
        let start = std::time::Instant::now();
        let cells = accuracy_table(&cfg)?;
        println!(
            "camera {below} m below the face centre, {draws} draws per cell ({:.1} s):\n{}",
            start.elapsed().as_secs_f64(),
            format_accuracy_table(&cells)
        );
    }
    Ok(())
}
