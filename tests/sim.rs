//! Simulation of trajectories planned by the real pipeline (the library's public API). The
//! simulator's own tests, on references built by a test-local flatness map, are unit tests
//! (`src/tools/sim_tests.rs`).

// ---------------------------------------------------------------------------------------
// Trajectories planned by the real pipeline: the flatness chain's inputs, integrated, must
// reproduce the planned trajectory (an independent check of states, rates and rotor speeds).

mod pipeline {
    use flipsnap::flatness::HybridTrajectory;
    use flipsnap::model::Posture::{self, Minus, Plus};
    use flipsnap::model::{Modes, Problem, Timing, Waypoint};
    use flipsnap::tools::{Controller, SimOptions, simulate};
    use flipsnap::{PlanOptions, Status, plan};

    pub fn planned(
        name: &str,
        wps: &[[f64; 3]],
        postures: &[Posture],
        speed: f64,
    ) -> HybridTrajectory {
        let mut p = Problem::new(
            name,
            wps.iter().map(|&w| Waypoint::at(w)).collect(),
            Timing::NominalSpeed(speed),
        );
        p.modes = Modes::Fixed(postures.to_vec());
        let plan = plan(&p, &PlanOptions::default()).unwrap();
        assert_eq!(plan.status, Status::Optimal, "{name}: {}", plan.message);
        plan.found.unwrap().trajectory
    }

    /// Feed-forward within 1 cm for the first second and (these gentle trajectories) within
    /// 0.1 mm overall; the closed loop under 1 mm RMS; the closed loop corrects an offset.
    pub fn check(traj: &HybridTrajectory, name: &str) {
        let ff = SimOptions {
            controller: Controller::FeedForward,
            ..SimOptions::default()
        };
        let first = simulate(
            traj,
            &SimOptions {
                duration: Some(1.0),
                ..ff.clone()
            },
        )
        .unwrap();
        assert!(
            first.max_position_error < 0.01,
            "{name} feed-forward, first second: {first:?}"
        );
        let se3 = simulate(traj, &SimOptions::default()).unwrap();
        assert!(se3.rms_position_error < 1e-3, "{name} se3: {se3:?}");
        assert!(!se3.diverged);
        let off = SimOptions {
            initial_position_offset: [0.05, -0.05, 0.05],
            ..SimOptions::default()
        };
        let r = simulate(traj, &off).unwrap();
        assert!(
            r.final_position_error < 0.2 * r.max_position_error,
            "{name} offset: {r:?}"
        );
    }

    #[test]
    fn upright_is_reproduced_by_its_own_inputs() {
        let traj = planned(
            "upright",
            &[[0.0, 0.0, 0.0], [1.0, 0.5, 1.0], [2.0, 1.5, 1.0]],
            &[Plus, Plus],
            1.0,
        );
        check(&traj, "upright");
        let ff = SimOptions {
            controller: Controller::FeedForward,
            ..SimOptions::default()
        };
        let r = simulate(&traj, &ff).unwrap();
        assert!(r.max_position_error < 1e-4, "{r:?}");
        assert!(r.max_attitude_error < 1e-4, "{r:?}");
    }

    #[test]
    fn flip_through_free_fall_is_tracked() {
        let wps = [
            [0.0, 0.0, 0.0],
            [0.0, 2.5, 1.0],
            [0.0, 5.0, 2.5],
            [0.0, 7.5, 4.0],
            [0.0, 10.0, 5.0],
        ];
        let traj = planned("flip", &wps, &[Plus, Plus, Minus, Minus], 1.5);
        assert_eq!(traj.switch_waypoints, vec![2]);
        check(&traj, "flip");
        // The angular acceleration (hence the moments and rotor speeds) jumps at the switch
        // (the translation fixes the acceleration there, so the 5th derivative is free to
        // jump); with the step grid aligned on the waypoints the open loop still reproduces
        // the whole flight, and RK4 keeps its fourth order.
        let ts = traj.knots[2];
        let (before, after) = (traj.state(ts - 1e-9), traj.state(ts));
        assert!(after.thrust <= 0.0 && before.thrust >= 0.0);
        let run = |rate: f64| {
            let ff = SimOptions {
                controller: Controller::FeedForward,
                rate_hz: rate,
                ..SimOptions::default()
            };
            simulate(&traj, &ff).unwrap()
        };
        let (r500, r1000) = (run(500.0), run(1000.0));
        assert!(
            r500.max_position_error < 1e-3 && r500.max_attitude_error < 1e-3,
            "{r500:?}"
        );
        assert!(
            r1000.max_position_error < r500.max_position_error / 8.0,
            "{r500:?} {r1000:?}"
        );
    }
}

// ---------------------------------------------------------------------------------------
// Every shipped fixed-posture problem (problems/*.toml), simulated.

#[test]
fn shipped_fixed_posture_problems_are_tracked() {
    use flipsnap::model::Modes;
    use flipsnap::tools::{Controller, SimOptions, simulate};
    use flipsnap::{PlanOptions, Status, plan_validated};
    let files = crate::util::shipped_problem_files();
    let mut simulated = Vec::new();
    for path in &files {
        let file = path.display().to_string();
        let text = std::fs::read_to_string(path).unwrap();
        let problem = flipsnap::files::parse_problem(&text, &file).unwrap();
        if !matches!(problem.modes, Modes::Fixed(_)) {
            continue;
        }
        let plan = plan_validated(&problem, &PlanOptions::default()).unwrap();
        assert_eq!(plan.status, Status::Optimal, "{file}: {}", plan.message);
        let traj = plan.found.unwrap().trajectory;
        let ff = SimOptions {
            controller: Controller::FeedForward,
            ..SimOptions::default()
        };
        let first = simulate(
            &traj,
            &SimOptions {
                duration: Some(1.0),
                ..ff.clone()
            },
        )
        .unwrap();
        assert!(
            first.max_position_error < 0.01,
            "{file} feed-forward, first second: {first:?}"
        );
        let se3 = simulate(&traj, &SimOptions::default()).unwrap();
        assert!(se3.rms_position_error < 1e-3, "{file} se3: {se3:?}");
        assert!(
            !se3.rotor_limit_exceeded && !se3.diverged,
            "{file} se3: {se3:?}"
        );
        let all = simulate(&traj, &ff).unwrap();
        eprintln!(
            "{}: feed-forward max {:.2e} m, se3 rms {:.2e} m, max attitude error {:.2e} rad, max |s| {:.0}",
            problem.name,
            all.max_position_error,
            se3.rms_position_error,
            se3.max_attitude_error,
            se3.max_abs_rotor_speed
        );
        simulated.push(problem.name);
    }
    assert!(
        !simulated.is_empty(),
        "no fixed-posture problem in {}",
        crate::util::problems_dir().display()
    );
}
