//! `flipsnap plot`.

use super::Failure;
use flipsnap::flatness::HybridTrajectory;
use std::path::{Path, PathBuf};

/// Arguments of `flipsnap plot`: the path from above (x-y) and from the side (y-z) with the
/// waypoints (start green, goal red), the acceleration in the plane of motion with the
/// free-fall point (0, -g), and b3's components over time with the posture (+/-) and chart
/// (N/S) zones shaded, as one SVG written atomically. Exit 2 for an unreadable file, a missing
/// key or a non-optimal status.
#[derive(clap::Args, Debug)]
pub struct PlotArgs {
    /// Trajectory JSON (status "optimal").
    pub trajectory: PathBuf,
    /// SVG file to write.
    #[arg(long, short)]
    pub output: PathBuf,
}

/// Reads and checks a trajectory JSON file; every error names the file (and the key).
/// Returns the trajectory and the problem name (the `problem` key, else the file stem).
pub fn read_trajectory_file(path: &Path) -> Result<(HybridTrajectory, String), Failure> {
    let file = path.display().to_string();
    let text = super::io::read_text(path)?;
    let json: serde_json::Value = serde_json::from_str(&text)
        .map_err(|e| Failure::input(format!("{file}: not valid JSON: {e}")))?;
    let traj = flipsnap::files::read_trajectory(&json)
        .map_err(|e| Failure::input(format!("{file}: {e}")))?;
    let name = json
        .get("problem")
        .and_then(|p| p.as_str())
        .map(str::to_string)
        .unwrap_or_else(|| {
            path.file_stem()
                .map(|s| s.to_string_lossy().to_string())
                .unwrap_or_default()
        });
    Ok((traj, name))
}

/// Runs the subcommand.
pub fn run(args: PlotArgs) -> Result<i32, Failure> {
    let (traj, name) = read_trajectory_file(&args.trajectory)?;
    let svg = flipsnap::tools::figure_svg(&traj, &name)
        .map_err(|e| Failure::input(format!("{}: {e}", args.trajectory.display())))?;
    super::io::write_atomic(&args.output, svg.as_bytes())?;
    Ok(0)
}
