//! `waymark eval BUILT.yaml TRUTH.yaml`: the paper's map-quality evaluation (after
//! Yagfarov et al. 2018) of a built map against a ground-truth map, and the ATE of a
//! trajectory.
//!
//! The algorithms live in [`waymark_maps::eval`]; this module loads the files, prints the
//! numbers (or one JSON object) and draws `overlay.png`: truth obstacles black, the
//! aligned built obstacles red, cells where both agree purple, the true trajectory green
//! and the estimated one (moved by the map's alignment) orange. Everything is computed
//! before the picture is written, and no input file is ever overwritten.

use std::fmt;
use std::path::{Path, PathBuf};

use anyhow::{Context, bail};
use clap::Args;
use nalgebra::Point2;
use waymark_maps::eval::{
    self, Alignment, Ate, EvalConfig, MapEval, StampedPose, ate, ate_with_alignment,
    read_trajectory_csv,
};
use waymark_maps::grid::{FREE, OccupancyGrid};
use waymark_maps::pose::{Pose2, heading, pose2, position};
use waymark_maps::ros;

use crate::files::write_atomic;
use waymark_pipeline::render::{Canvas, Rgb, colour};

/// Arguments of `waymark eval`.
#[derive(Args, Debug, Clone)]
pub struct EvalArgs {
    /// The built map (ROS map.yaml).
    pub built: PathBuf,
    /// The ground-truth map (ROS map.yaml).
    pub truth: PathBuf,
    /// The estimated trajectory (CSV `t_s,x_m,y_m,theta_rad`), in the built map's frame.
    #[arg(long, requires = "truth_trajectory")]
    pub trajectory: Option<PathBuf>,
    /// The true trajectory (same CSV format), in the ground truth's frame.
    #[arg(long, requires = "trajectory")]
    pub truth_trajectory: Option<PathBuf>,
    /// An initial guess of the built map's pose in the truth, `x,y,deg` (metres,
    /// degrees): ICP starts there instead of searching every rotation.
    #[arg(long, value_parser = parse_initial, allow_hyphen_values = true)]
    pub initial: Option<Pose2>,
    /// Compare without aligning (the two maps already share a frame).
    #[arg(long, conflicts_with = "initial")]
    pub no_icp: bool,
    /// Where to write overlay.png (default: the built map's folder).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Print one JSON object instead of the summary.
    #[arg(long)]
    pub json: bool,
}

/// Parses `x,y,deg` into a pose (degrees converted here, once).
pub fn parse_initial(s: &str) -> Result<Pose2, String> {
    let v: Vec<f64> = s
        .split(',')
        .map(|f| f.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .map_err(|e| format!("expected x,y,deg (metres, metres, degrees): {e}"))?;
    match v.as_slice() {
        &[x, y, deg] if v.iter().all(|a| a.is_finite()) => Ok(pose2(x, y, deg.to_radians())),
        _ => Err(format!(
            "expected three finite numbers x,y,deg (metres, metres, degrees), found `{s}`"
        )),
    }
}

/// The trajectory part of an evaluation.
#[derive(Clone, Debug)]
pub struct TrajectoryEval {
    /// ATE with the trajectory's own least-squares alignment (Sturm et al. 2012): the
    /// headline number.
    pub ate: Ate,
    /// ATE with the map's ICP alignment `truth_from_built` (the estimate lives in the
    /// built map's frame): also shows how well the map alignment explains the track.
    pub ate_map_aligned: Ate,
    /// The estimated trajectory as read.
    pub estimate: Vec<StampedPose>,
    /// The true trajectory as read.
    pub truth: Vec<StampedPose>,
}

/// What `waymark eval` computed and wrote.
#[derive(Clone, Debug)]
pub struct EvalReport {
    /// The built map file.
    pub built: PathBuf,
    /// The ground-truth map file.
    pub truth: PathBuf,
    /// The map metrics.
    pub map: MapEval,
    /// The trajectory metrics, when trajectories were given.
    pub trajectory: Option<TrajectoryEval>,
    /// The overlay picture written.
    pub overlay: PathBuf,
}

/// The evaluation settings the arguments ask for.
pub fn eval_config(args: &EvalArgs) -> EvalConfig {
    let alignment = match (args.no_icp, args.initial) {
        (true, _) => Alignment::Identity,
        (false, Some(guess)) => Alignment::FromGuess(guess),
        (false, None) => Alignment::Global,
    };
    EvalConfig {
        alignment,
        ..EvalConfig::default()
    }
}

/// The image file a `map.yaml` points to (for the never-overwrite check).
fn map_image(yaml: &Path) -> Option<PathBuf> {
    let text = std::fs::read_to_string(yaml).ok()?;
    let meta = ros::parse_map_yaml(&text).ok()?;
    Some(yaml.parent().unwrap_or(Path::new(".")).join(meta.image))
}

/// Runs `waymark eval` on files: loads both maps (and trajectories), evaluates, and
/// writes `overlay.png` into `--out` (default: the built map's folder).
pub fn evaluate_files(args: &EvalArgs) -> anyhow::Result<EvalReport> {
    let built = ros::load_map(&args.built).context("cannot load the built map")?;
    let truth = ros::load_map(&args.truth).context("cannot load the ground-truth map")?;
    let map = eval::evaluate(&built, &truth, &eval_config(args))
        .with_context(|| format!("cannot evaluate {}", args.built.display()))?;
    let trajectory = match (&args.trajectory, &args.truth_trajectory) {
        (Some(est), Some(tru)) => {
            let read =
                |p: &Path| read_trajectory_csv(p).with_context(|| format!("in {}", p.display()));
            let (estimate, truth_t) = (read(est)?, read(tru)?);
            let a = ate(&estimate, &truth_t).context("cannot compute the ATE")?;
            let m = ate_with_alignment(&estimate, &truth_t, &map.truth_from_built)
                .context("cannot compute the ATE")?;
            Some(TrajectoryEval {
                ate: a,
                ate_map_aligned: m,
                estimate,
                truth: truth_t,
            })
        }
        (None, None) => None,
        _ => bail!("--trajectory and --truth-trajectory go together"),
    };
    let png = overlay_png(&map, truth.resolution, trajectory.as_ref())?;
    let out = match &args.out {
        Some(o) => o.clone(),
        None => args
            .built
            .parent()
            .map_or_else(|| PathBuf::from("."), Path::to_path_buf),
    };
    let overlay = out.join("overlay.png");
    let inputs = [Some(args.built.clone()), Some(args.truth.clone())]
        .into_iter()
        .chain([map_image(&args.built), map_image(&args.truth)])
        .chain([args.trajectory.clone(), args.truth_trajectory.clone()])
        .flatten();
    let target = overlay.canonicalize().ok();
    for input in inputs {
        if target.is_some() && input.canonicalize().ok() == target {
            bail!(
                "refusing to overwrite the input file {} with the overlay; choose another --out",
                input.display()
            );
        }
    }
    std::fs::create_dir_all(&out).with_context(|| format!("cannot create {}", out.display()))?;
    write_atomic(&overlay, &png)?;
    Ok(EvalReport {
        built: args.built.clone(),
        truth: args.truth.clone(),
        map,
        trajectory,
        overlay,
    })
}

/// Truth obstacles only.
const TRUTH: Rgb = [0, 0, 0];
/// Aligned built obstacles only.
const BUILT: Rgb = [225, 30, 30];
/// Cells holding both.
const BOTH: Rgb = [150, 40, 190];

/// The overlay picture (PNG bytes) on a white grid of `cell_m` covering every point:
/// truth obstacles black, aligned built obstacles red, both purple, trajectories (if
/// any) green (truth) and orange (estimate moved by the map's alignment).
pub fn overlay_png(
    map: &MapEval,
    cell_m: f64,
    trajectory: Option<&TrajectoryEval>,
) -> anyhow::Result<Vec<u8>> {
    let est_track: Vec<Point2<f64>> = trajectory.map_or_else(Vec::new, |t| {
        t.estimate
            .iter()
            .map(|p| map.truth_from_built * position(&p.pose))
            .collect()
    });
    let true_track: Vec<Point2<f64>> = trajectory.map_or_else(Vec::new, |t| {
        t.truth.iter().map(|p| position(&p.pose)).collect()
    });
    let all = || {
        map.truth_points
            .iter()
            .chain(&map.built_points)
            .chain(&est_track)
            .chain(&true_track)
    };
    let (mut x0, mut y0, mut x1, mut y1) = (f64::MAX, f64::MAX, f64::MIN, f64::MIN);
    for p in all() {
        (x0, y0, x1, y1) = (x0.min(p.x), y0.min(p.y), x1.max(p.x), y1.max(p.y));
    }
    if !(x0.is_finite() && x1.is_finite() && cell_m > 0.0) {
        bail!("nothing to draw");
    }
    let margin = 10.0 * cell_m;
    let w = ((x1 - x0 + 2.0 * margin) / cell_m).ceil() as usize + 1;
    let h = ((y1 - y0 + 2.0 * margin) / cell_m).ceil() as usize + 1;
    if w.saturating_mul(h) > 64_000_000 {
        bail!("the maps span {w} × {h} cells: too large for an overlay picture");
    }
    let grid = OccupancyGrid::new(w, h, cell_m, [x0 - margin, y0 - margin], FREE);
    let mut flags = vec![0u8; w * h];
    for (points, bit) in [(&map.truth_points, 1u8), (&map.built_points, 2u8)] {
        for p in points {
            if let Some(c) = grid.cell_at(*p) {
                flags[grid.index(c)] |= bit;
            }
        }
    }
    let mut canvas = Canvas::of_grid(&grid, 1000);
    for (i, &f) in flags.iter().enumerate() {
        let c = match f {
            1 => TRUTH,
            2 => BUILT,
            3 => BOTH,
            _ => continue,
        };
        canvas.fill_cell(grid.cell_of_index(i), c);
    }
    let width = canvas.route_width() * 0.5;
    canvas.polyline(&true_track, width, colour::ROUTE);
    canvas.polyline(&est_track, width, colour::TRACK);
    Ok(canvas.encode_png()?)
}

fn cm(m: f64) -> String {
    format!("{:.1} cm", m * 100.0)
}

impl fmt::Display for EvalReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let m = &self.map;
        let t = &m.truth_from_built;
        match &m.icp {
            Some(r) => writeln!(
                f,
                "ICP: built → truth x {:.3} m, y {:.3} m, {:.2}° ({} start{}, {} iterations, {}; {:.1} % of built obstacles within {:.2} m)",
                t.translation.x,
                t.translation.y,
                heading(t).to_degrees(),
                r.candidates,
                if r.candidates == 1 { "" } else { "s" },
                r.iterations,
                if r.converged {
                    "converged"
                } else {
                    "NOT converged"
                },
                r.inlier_fraction * 100.0,
                EvalConfig::default().icp.end_correspondence_m,
            )?,
            None => writeln!(f, "no alignment (--no-icp): the maps share a frame")?,
        }
        let (fw, rv) = (&m.forward, &m.reverse);
        writeln!(
            f,
            "ADNN {:.3} cells ({}), RMSE {:.3} cells ({}): built → truth, cells of {}",
            fw.adnn_cells(),
            cm(fw.adnn_m),
            fw.rmse_cells(),
            cm(fw.rmse_m),
            cm(fw.cell_m)
        )?;
        writeln!(
            f,
            "reverse (truth → built, shows missing walls): ADNN {:.3} cells ({}), RMSE {:.3} cells ({})",
            rv.adnn_cells(),
            cm(rv.adnn_m),
            rv.rmse_cells(),
            cm(rv.rmse_m)
        )?;
        writeln!(
            f,
            "obstacle points (thresholded at 65, thinned): {} built, {} truth",
            fw.points, rv.points
        )?;
        if let Some(tr) = &self.trajectory {
            let (a, b) = (&tr.ate, &tr.ate_map_aligned);
            writeln!(
                f,
                "ATE {:.3} m RMSE (mean {:.3} m, max {:.3} m; {} poses compared, {} outside the true time span); with the map's alignment {:.3} m",
                a.rmse_m, a.mean_m, a.max_m, a.pairs, a.skipped, b.rmse_m
            )?;
        }
        for w in &m.warnings {
            writeln!(f, "warning: {w}")?;
        }
        write!(f, "wrote {}", self.overlay.display())
    }
}

fn ate_json(a: &Ate) -> serde_json::Value {
    let t = &a.truth_from_estimate;
    serde_json::json!({
        "rmse_m": a.rmse_m,
        "mean_m": a.mean_m,
        "max_m": a.max_m,
        "pairs": a.pairs,
        "skipped": a.skipped,
        "truth_from_estimate": { "x_m": t.translation.x, "y_m": t.translation.y, "theta_deg": heading(t).to_degrees() },
    })
}

impl EvalReport {
    /// The report as one JSON object.
    pub fn to_json(&self) -> serde_json::Value {
        let m = &self.map;
        let t = &m.truth_from_built;
        let dist = |d: &eval::Distances| {
            serde_json::json!({
                "points": d.points,
                "adnn_m": d.adnn_m,
                "adnn_cells": d.adnn_cells(),
                "rmse_m": d.rmse_m,
                "rmse_cells": d.rmse_cells(),
                "max_m": d.max_m,
                "cell_m": d.cell_m,
            })
        };
        serde_json::json!({
            "built": self.built.display().to_string(),
            "truth": self.truth.display().to_string(),
            "truth_from_built": { "x_m": t.translation.x, "y_m": t.translation.y, "theta_deg": heading(t).to_degrees() },
            "icp": m.icp.as_ref().map(|r| serde_json::json!({
                "iterations": r.iterations,
                "converged": r.converged,
                "inlier_fraction": r.inlier_fraction,
                "candidates": r.candidates,
            })),
            "adnn_m": m.forward.adnn_m,
            "adnn_cells": m.forward.adnn_cells(),
            "rmse_m": m.forward.rmse_m,
            "rmse_cells": m.forward.rmse_cells(),
            "forward": dist(&m.forward),
            "reverse": dist(&m.reverse),
            "ate": self.trajectory.as_ref().map(|tr| ate_json(&tr.ate)),
            "ate_map_aligned": self.trajectory.as_ref().map(|tr| ate_json(&tr.ate_map_aligned)),
            "warnings": m.warnings.iter().map(ToString::to_string).collect::<Vec<_>>(),
            "overlay": self.overlay.display().to_string(),
        })
    }
}

/// `waymark eval`: evaluates and prints the summary (or JSON).
pub fn run(args: &EvalArgs) -> anyhow::Result<()> {
    let report = evaluate_files(args)?;
    if args.json {
        crate::outln!("{}", report.to_json())?;
    } else {
        crate::outln!("{report}")?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use waymark_maps::eval::{StampedPose, write_trajectory_csv};
    use waymark_maps::grid::OCCUPIED;

    /// An L-shaped room with an inner wall, one cell thick walls, 5 cm cells.
    fn room(origin: [f64; 3]) -> OccupancyGrid {
        let mut g = OccupancyGrid::new(160, 120, 0.05, [0.0, 0.0], FREE);
        g.origin = origin;
        for x in 5..155 {
            g.set((x, 5), OCCUPIED);
        }
        for x in 5..80 {
            g.set((x, 115), OCCUPIED);
        }
        for x in 80..155 {
            g.set((x, 60), OCCUPIED);
        }
        for y in 5..116 {
            g.set((5, y), OCCUPIED);
        }
        for y in 60..116 {
            g.set((80, y), OCCUPIED);
        }
        for y in 5..61 {
            g.set((154, y), OCCUPIED);
        }
        for y in 30..90 {
            g.set((40, y), OCCUPIED);
        }
        g
    }

    fn args(built: PathBuf, truth: PathBuf, out: PathBuf) -> EvalArgs {
        EvalArgs {
            built,
            truth,
            trajectory: None,
            truth_trajectory: None,
            initial: None,
            no_icp: false,
            out: Some(out),
            json: false,
        }
    }

    #[test]
    fn evaluates_a_moved_map_and_writes_the_overlay() {
        let dir = tempfile::tempdir().unwrap();
        let truth_path = ros::save_map(&room([0.0, 0.0, 0.0]), dir.path(), "truth").unwrap();
        // The same room in the frame of its first marker: moved and turned by 30°.
        let built_path = ros::save_map(
            &room([1.5, -2.0, std::f64::consts::FRAC_PI_6]),
            dir.path(),
            "built",
        )
        .unwrap();
        // Trajectories: the truth walks the room; the estimate is the same walk in the
        // built frame with a 5 cm offset.
        let truth_traj: Vec<StampedPose> = (0..200)
            .map(|k| StampedPose {
                t_s: k as f64 * 0.5,
                pose: pose2(1.0 + 0.03 * k as f64, 1.0 + 0.01 * k as f64, 0.1),
            })
            .collect();
        let built_from_truth = pose2(1.5, -2.0, std::f64::consts::FRAC_PI_6);
        let est: Vec<StampedPose> = truth_traj
            .iter()
            .map(|p| StampedPose {
                t_s: p.t_s,
                pose: built_from_truth * pose2(0.05, 0.0, 0.0) * p.pose,
            })
            .collect();
        write_trajectory_csv(&dir.path().join("est.csv"), &est).unwrap();
        write_trajectory_csv(&dir.path().join("true.csv"), &truth_traj).unwrap();
        let out = dir.path().join("eval");
        let mut a = args(built_path, truth_path, out.clone());
        a.trajectory = Some(dir.path().join("est.csv"));
        a.truth_trajectory = Some(dir.path().join("true.csv"));
        let r = evaluate_files(&a).unwrap();
        assert!(r.map.forward.adnn_cells() < 0.05, "{}", r);
        let err = r.map.truth_from_built * built_from_truth;
        assert!(err.translation.vector.norm() < 0.01, "{r}");
        let tr = r.trajectory.as_ref().unwrap();
        // A constant 5 cm offset in the world: the trajectory's own
        // alignment absorbs it, the map's alignment shows it.
        assert!(tr.ate.rmse_m < 1e-6, "{:?}", tr.ate);
        assert!(
            (tr.ate_map_aligned.rmse_m - 0.05).abs() < 0.01,
            "{:?}",
            tr.ate_map_aligned
        );
        let png = std::fs::read(out.join("overlay.png")).unwrap();
        assert_eq!(&png[1..4], b"PNG");
        let text = r.to_string();
        assert!(text.contains("ADNN") && text.contains("ATE"), "{text}");
        let json = r.to_json();
        assert!(json["adnn_cells"].as_f64().unwrap() < 0.05);
        assert!(json["ate"]["rmse_m"].as_f64().unwrap() < 1e-6);

        // Without ICP the 30° turn shows as a large error; ICP from a rough --initial
        // (the truth is -0.30 m, 2.48 m, -30°) finds it too.
        let mut a = args(r.built.clone(), r.truth.clone(), out.clone());
        a.no_icp = true;
        assert!(evaluate_files(&a).unwrap().map.forward.adnn_cells() > 5.0);
        let mut a = args(r.built.clone(), r.truth.clone(), out);
        a.initial = Some(parse_initial("-0.2,2.4,-28").unwrap());
        let e = evaluate_files(&a).unwrap().map;
        assert!(e.forward.adnn_cells() < 0.05, "{:?}", e.forward);
        assert_eq!(e.icp.unwrap().candidates, 1);
    }

    #[test]
    fn missing_files_and_empty_maps_are_clear_errors_and_write_nothing() {
        let dir = tempfile::tempdir().unwrap();
        let truth_path = ros::save_map(&room([0.0, 0.0, 0.0]), dir.path(), "truth").unwrap();
        let out = dir.path().join("out");
        let missing = dir.path().join("absent.yaml");
        let e = evaluate_files(&args(missing, truth_path.clone(), out.clone())).unwrap_err();
        let msg = format!("{e:#}");
        assert!(
            msg.contains("built map") && msg.contains("absent.yaml"),
            "{msg}"
        );
        let empty = OccupancyGrid::new(50, 50, 0.05, [0.0, 0.0], FREE);
        let empty_path = ros::save_map(&empty, dir.path(), "empty").unwrap();
        let e = evaluate_files(&args(empty_path, truth_path.clone(), out.clone())).unwrap_err();
        let msg = format!("{e:#}");
        assert!(msg.contains("built map has no obstacle cells"), "{msg}");
        let mut a = args(truth_path.clone(), truth_path.clone(), out.clone());
        std::fs::write(
            dir.path().join("bad.csv"),
            "t_s,x_m,y_m,theta_rad\n0,0,zero,0\n",
        )
        .unwrap();
        a.trajectory = Some(dir.path().join("bad.csv"));
        a.truth_trajectory = Some(dir.path().join("bad.csv"));
        let msg = format!("{:#}", evaluate_files(&a).unwrap_err());
        assert!(msg.contains("bad.csv") && msg.contains("line 2"), "{msg}");
        assert!(!out.exists(), "nothing may be written");
        // The overlay never replaces an input.
        std::fs::copy(&truth_path, dir.path().join("overlay.png")).unwrap();
        let a = args(
            dir.path().join("overlay.png"),
            truth_path,
            dir.path().to_path_buf(),
        );
        assert!(evaluate_files(&a).is_err());
        assert!(parse_initial("1,2").is_err() && parse_initial("1,2,x").is_err());
        assert!(parse_initial("-1.5,2,90").is_ok());
    }
}
