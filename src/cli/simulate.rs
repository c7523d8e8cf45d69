//! `flipsnap simulate`.

use super::Failure;
use flipsnap::tools::{Controller, SimOptions, SimReport, simulate};
use std::path::PathBuf;

/// Arguments of `flipsnap simulate`: integrates the rigid-body model (paper eqs. 1-2,
/// quaternion kinematics, RK4) along an optimal trajectory JSON, driven by the trajectory's
/// rotor speeds alone (`feedforward`) or by the bidirectional SE(3) tracking controller
/// (`se3`), and prints the position and attitude errors and the rotor speeds used. Exit 2 for
/// an unreadable file, a missing key or a non-optimal status.
#[derive(clap::Args, Debug)]
pub struct SimulateArgs {
    /// Trajectory JSON (status "optimal").
    pub trajectory: PathBuf,
    /// Integration steps per second (RK4), Hz.
    #[arg(long, default_value_t = 500.0)]
    pub rate: f64,
    /// Inputs: the trajectory's rotor speeds (open loop) or the SE(3) tracking controller.
    #[arg(long, value_parser = ["feedforward", "se3"], default_value = "se3")]
    pub controller: String,
    /// Initial position offset added to the planned start, m (e.g. `--offset 0.1,0,-0.05`),
    /// to exercise the feedback.
    #[arg(
        long,
        value_delimiter = ',',
        value_name = "X,Y,Z",
        allow_hyphen_values = true
    )]
    pub offset: Option<Vec<f64>>,
    /// Print the report as JSON on stdout instead of text.
    #[arg(long)]
    pub json: bool,
}

fn report_text(file: &str, r: &SimReport) -> String {
    format!(
        "{file}: simulated {:.3} s with {} ({} RK4 steps at {} Hz)\n\
         position error: rms {:.3e} m, max {:.3e} m, final {:.3e} m\n\
         attitude error: max {:.3e} rad ({:.4} deg)\n\
         rotor speed: max |s| {:.1} rad/s, limit {:.1} rad/s{}{}\n",
        r.duration,
        r.controller.name(),
        r.steps,
        r.rate_hz,
        r.rms_position_error,
        r.max_position_error,
        r.final_position_error,
        r.max_attitude_error,
        r.max_attitude_error_deg,
        r.max_abs_rotor_speed,
        r.max_rotor_speed,
        if r.rotor_limit_exceeded {
            " (EXCEEDED)"
        } else {
            " (within)"
        },
        if r.diverged {
            "\nthe simulation diverged (non-finite state); errors up to then"
        } else {
            ""
        },
    )
}

fn report_json(file: &str, r: &SimReport) -> serde_json::Value {
    serde_json::json!({
        "trajectory": file,
        "controller": r.controller.name(),
        "rate_hz": r.rate_hz,
        "steps": r.steps,
        "duration": r.duration,
        "rms_position_error": r.rms_position_error,
        "max_position_error": r.max_position_error,
        "final_position_error": r.final_position_error,
        "max_attitude_error": r.max_attitude_error,
        "max_attitude_error_deg": r.max_attitude_error_deg,
        "max_abs_rotor_speed": r.max_abs_rotor_speed,
        "max_rotor_speed": r.max_rotor_speed,
        "rotor_limit_exceeded": r.rotor_limit_exceeded,
        "diverged": r.diverged,
    })
}

/// Runs the subcommand.
pub fn run(args: SimulateArgs) -> Result<i32, Failure> {
    let file = args.trajectory.display().to_string();
    if !(args.rate.is_finite() && args.rate > 0.0) {
        return Err(Failure::input(format!(
            "--rate: expected a positive number of steps per second, found {}",
            args.rate
        )));
    }
    let offset = match &args.offset {
        None => [0.0; 3],
        Some(v) if v.len() == 3 && v.iter().all(|x| x.is_finite()) => [v[0], v[1], v[2]],
        Some(_) => {
            return Err(Failure::input(
                "--offset: expected three finite numbers x,y,z in metres",
            ));
        }
    };
    let (traj, _) = super::plot::read_trajectory_file(&args.trajectory)?;
    let controller = Controller::from_name(&args.controller).ok_or_else(|| {
        Failure::input(format!(
            "--controller: expected feedforward or se3, found {}",
            args.controller
        ))
    })?;
    let options = SimOptions {
        rate_hz: args.rate,
        controller,
        initial_position_offset: offset,
        ..SimOptions::default()
    };
    let report = simulate(&traj, &options).map_err(|e| Failure::input(format!("{file}: {e}")))?;
    if args.json {
        println!(
            "{}",
            serde_json::to_string_pretty(&report_json(&file, &report)).unwrap_or_default()
        );
    } else {
        print!("{}", report_text(&file, &report));
    }
    Ok(0)
}
