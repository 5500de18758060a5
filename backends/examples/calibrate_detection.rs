//! Fits the detectability model ([`waymark_maps::placement::detection`]) to the real
//! ArUco detector on the rendered camera, and checks the fit on poses it never saw.
//!
//! `cargo run --release -p waymark-backends --features opencv --example calibrate_detection`
//! (`WAYMARK_CALIBRATION_DRAWS=N` frames per pose, default 5).

use waymark_backends::sim::camera::{detection_calibration_sets, detection_samples};
use waymark_maps::placement::detection::{Detection, agreement, fit};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let draws = std::env::var("WAYMARK_CALIBRATION_DRAWS")
        .ok()
        .and_then(|d| d.parse().ok())
        .unwrap_or(5);
    let base = Detection::default();
    let (tuning, held_out) = detection_calibration_sets(draws);
    let start = std::time::Instant::now();
    let mut fit_on = Vec::new();
    for cfg in &tuning {
        fit_on.extend(detection_samples(cfg, &base)?);
    }
    let mut check_on = Vec::new();
    for cfg in &held_out {
        check_on.extend(detection_samples(cfg, &base)?);
    }
    let fitted = fit(&base, &fit_on);
    println!(
        "{draws} draws per pose, {} tuning poses, {} held-out poses ({:.0} s)",
        fit_on.len(),
        check_on.len(),
        start.elapsed().as_secs_f64()
    );
    println!(
        "fitted: max incidence {:.1}°, min side {:.1} px",
        fitted.max_incidence_deg, fitted.min_side_px
    );
    for (name, model) in [("fitted", fitted), ("in use (Detection::default)", base)] {
        for (set, samples) in [("tuning", &fit_on), ("held out", &check_on)] {
            let a = agreement(&model, samples);
            println!(
                "{name} on {set}: {}/{} agree ({:.1} %), {} over-claims, {} under-claims",
                a.agree,
                a.samples,
                100.0 * a.rate(),
                a.over_claims,
                a.under_claims
            );
        }
    }
    println!("\nheld-out poses (cos θ, side px, rate, model):");
    for s in &check_on {
        println!(
            "  θ {:5.1}°  {:6.1} px  {:.2}  {}",
            s.cos_incidence.clamp(-1.0, 1.0).acos().to_degrees(),
            s.side_px,
            s.detection_rate,
            if base.accepts(s.cos_incidence, s.side_px) {
                "seen"
            } else {
                "-"
            }
        );
    }
    Ok(())
}
