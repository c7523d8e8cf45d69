//! The planning problem: waypoints, timing, vehicle, hybrid-mode choice and constraints.
//!
//! A [`Problem`] is plain data in SI units (angles in radians, axes normalised). It is built
//! either in code or by [`crate::files::problem_toml`] from a version-1 TOML problem file; in both cases
//! [`Problem::validate`] checks the semantic rules of the problem format before planning
//! (they live in [`crate::model::validation`], with the defaults and the resource budgets).

use crate::model::error::InputError;
use crate::model::mode::Posture;

/// Vehicle parameters (the problem format's `[vehicle]`).
#[derive(Clone, Debug, PartialEq)]
pub struct Vehicle {
    /// kg.
    pub mass: f64,
    /// kg m^2, diagonal of the body-frame inertia.
    pub inertia: [f64; 3],
    /// m, centre to rotor ('+' layout: rotors on +b1, +b2, -b1, -b2).
    pub arm_length: f64,
    /// N/(rad/s)^2, thrust = k_f s |s|.
    pub k_f: f64,
    /// N m/(rad/s)^2, drag torque coefficient.
    pub k_m: f64,
    /// rad/s; a trajectory needing |s_i| above this is not flyable.
    pub max_rotor_speed: f64,
}

impl Vehicle {
    /// The `crazyflie2` preset (RotorPy's Crazyflie 2.0 parameters).
    pub fn crazyflie2() -> Vehicle {
        Vehicle {
            mass: 0.030,
            inertia: [1.43e-5, 1.43e-5, 2.89e-5],
            arm_length: 0.043,
            k_f: 2.3e-8,
            k_m: 7.8e-10,
            max_rotor_speed: 2500.0,
        }
    }
}

impl Default for Vehicle {
    fn default() -> Self {
        Vehicle::crazyflie2()
    }
}

/// Segment timing rule (the problem format's `[timing]`).
#[derive(Clone, Debug, PartialEq)]
pub enum Timing {
    /// T_j = |w_{j+1} - w_j| / speed.
    NominalSpeed(f64),
    /// One duration per segment, s.
    Durations(Vec<f64>),
}

/// One waypoint with optional derivative constraints.
#[derive(Clone, Debug, PartialEq, Default)]
pub struct Waypoint {
    /// m.
    pub position: [f64; 3],
    /// m/s; at the first and last waypoint `None` means zero (hover).
    pub velocity: Option<[f64; 3]>,
    /// m/s^2; at the first and last waypoint `None` means zero (hover).
    pub acceleration: Option<[f64; 3]>,
    /// m/s^3; at the first and last waypoint `None` means zero (hover).
    pub jerk: Option<[f64; 3]>,
    /// rad, in the yaw chart active at this waypoint.
    pub yaw: Option<f64>,
}

impl Waypoint {
    /// A waypoint with only a position.
    pub fn at(position: [f64; 3]) -> Waypoint {
        Waypoint {
            position,
            ..Waypoint::default()
        }
    }
}

/// How posture sequences are searched.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum SearchMethod {
    /// Certified branch-and-bound over the mode graph.
    BranchAndBound,
    /// Every allowed sequence (the reference).
    Exhaustive,
}

impl SearchMethod {
    /// `"branch-and-bound"` or `"exhaustive"`.
    pub fn name(self) -> &'static str {
        match self {
            SearchMethod::BranchAndBound => "branch-and-bound",
            SearchMethod::Exhaustive => "exhaustive",
        }
    }
    /// Parses the names above.
    pub fn from_name(s: &str) -> Option<SearchMethod> {
        match s {
            "branch-and-bound" => Some(SearchMethod::BranchAndBound),
            "exhaustive" => Some(SearchMethod::Exhaustive),
            _ => None,
        }
    }
}

/// The sequence rules of a search (`start`, `end`, `max_switches`).
#[derive(Clone, Debug, PartialEq, Default)]
pub struct SequenceRules {
    /// Posture of the first segment.
    pub start: Option<Posture>,
    /// Posture of the last segment.
    pub end: Option<Posture>,
    /// At most this many posture changes.
    pub max_switches: Option<usize>,
}

/// Posture choice (the problem format's `[modes]`).
#[derive(Clone, Debug, PartialEq)]
pub enum Modes {
    /// A fixed posture for every segment.
    Fixed(Vec<Posture>),
    /// A search over posture sequences.
    Search {
        /// Search method.
        method: SearchMethod,
        /// Sequence rules.
        rules: SequenceRules,
    },
}

/// When an attitude constraint applies.
#[derive(Clone, Debug, PartialEq)]
pub enum AttitudeWhen {
    /// At this waypoint's instant.
    Waypoint(usize),
    /// At `samples` evenly spaced instants of `[t0, t1]`, ends included.
    Interval {
        /// s.
        t0: f64,
        /// s.
        t1: f64,
        /// >= 2.
        samples: usize,
    },
}

/// angle(b3, axis) <= half_angle, posture-aware: `eta (F . axis) >= |F| cos(half_angle)`.
#[derive(Clone, Debug, PartialEq)]
pub struct AttitudeConstraint {
    /// Unit vector.
    pub axis: [f64; 3],
    /// rad, in (0, pi/2].
    pub half_angle: f64,
    /// Instants.
    pub when: AttitudeWhen,
}

/// The listed segments stay inside an axis-aligned box at `samples` instants each.
#[derive(Clone, Debug, PartialEq)]
pub struct Corridor {
    /// Segment indices.
    pub segments: Vec<usize>,
    /// m.
    pub min: [f64; 3],
    /// m.
    pub max: [f64; 3],
    /// Instants per segment, evenly spaced in [0, T_j], ends included (>= 2).
    pub samples: usize,
}

/// A narrow window passed knife-edge (paper section VI-C, errata 3).
#[derive(Clone, Debug, PartialEq)]
pub struct Window {
    /// The window centre is this waypoint's position.
    pub waypoint: usize,
    /// Unit vector; velocity along it is zero at the passage (eq. 26).
    pub narrow_axis: [f64; 3],
    /// rad: b3 within this angle of the narrow axis near the passage.
    pub half_angle: f64,
    /// s before the passage.
    pub before: f64,
    /// s after the passage.
    pub after: f64,
    /// Instants on each side (>= 1).
    pub samples: usize,
}

/// The yaw pass's objective (the problem format's `[yaw] minimize`): the integral of the
/// squared 2nd, 3rd or 4th yaw derivative.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Default)]
pub enum YawObjective {
    /// `"acceleration"`: `integral (psi'')^2` (the default).
    #[default]
    Acceleration,
    /// `"jerk"`: `integral (psi''')^2`.
    Jerk,
    /// `"snap"`: `integral (psi'''')^2` (the paper's choice).
    Snap,
}

impl YawObjective {
    /// Every objective, in order of the derivative.
    pub const ALL: [YawObjective; 3] = [
        YawObjective::Acceleration,
        YawObjective::Jerk,
        YawObjective::Snap,
    ];
    /// Order of the minimised derivative (2, 3 or 4).
    pub fn order(self) -> usize {
        match self {
            YawObjective::Acceleration => 2,
            YawObjective::Jerk => 3,
            YawObjective::Snap => 4,
        }
    }
    /// `"acceleration"`, `"jerk"` or `"snap"`.
    pub fn name(self) -> &'static str {
        match self {
            YawObjective::Acceleration => "acceleration",
            YawObjective::Jerk => "jerk",
            YawObjective::Snap => "snap",
        }
    }
    /// Parses the names above.
    pub fn from_name(s: &str) -> Option<YawObjective> {
        YawObjective::ALL.into_iter().find(|o| o.name() == s)
    }
}

/// `[bench]`: fixed sequences that `flipsnap bench` compares with the search.
#[derive(Clone, Debug, PartialEq, Default)]
pub struct BenchSpec {
    /// Each a posture per segment.
    pub sequences: Vec<Vec<Posture>>,
}

/// A complete planning problem.
#[derive(Clone, Debug, PartialEq)]
pub struct Problem {
    /// Name (defaults to the file stem).
    pub name: String,
    /// Free text.
    pub description: String,
    /// m/s^2, > 0.
    pub gravity: f64,
    /// Vehicle.
    pub vehicle: Vehicle,
    /// Timing rule.
    pub timing: Timing,
    /// At least two.
    pub waypoints: Vec<Waypoint>,
    /// Posture choice.
    pub modes: Modes,
    /// alpha of the chart guards (eqs. 13-14), in (0, 1).
    pub chart_hysteresis: f64,
    /// Attitude cones.
    pub attitude: Vec<AttitudeConstraint>,
    /// Corridor boxes.
    pub corridors: Vec<Corridor>,
    /// Narrow windows.
    pub windows: Vec<Window>,
    /// Benchmark sequences.
    pub bench: BenchSpec,
    /// Objective of the yaw pass (`[yaw] minimize`).
    pub yaw_objective: YawObjective,
}

impl Problem {
    /// A problem with the given waypoints and timing, default vehicle, gravity 9.81,
    /// branch-and-bound search without rules, and no constraints.
    pub fn new(name: &str, waypoints: Vec<Waypoint>, timing: Timing) -> Problem {
        Problem {
            name: name.to_string(),
            description: String::new(),
            gravity: crate::model::validation::DEFAULT_GRAVITY,
            vehicle: Vehicle::crazyflie2(),
            timing,
            waypoints,
            modes: Modes::Search {
                method: SearchMethod::BranchAndBound,
                rules: SequenceRules::default(),
            },
            chart_hysteresis: crate::model::validation::DEFAULT_CHART_HYSTERESIS,
            attitude: Vec::new(),
            corridors: Vec::new(),
            windows: Vec::new(),
            bench: BenchSpec::default(),
            yaw_objective: YawObjective::default(),
        }
    }

    /// Number of segments (`waypoints - 1`).
    pub fn segment_count(&self) -> usize {
        self.waypoints.len().saturating_sub(1)
    }

    /// Segment durations T_j in seconds (call after [`Problem::validate`]).
    pub fn durations(&self) -> Vec<f64> {
        match &self.timing {
            Timing::Durations(d) => d.clone(),
            Timing::NominalSpeed(v) => self
                .waypoints
                .windows(2)
                .map(|w| {
                    let d: f64 = (0..3)
                        .map(|i| (w[1].position[i] - w[0].position[i]).powi(2))
                        .sum();
                    d.sqrt() / v
                })
                .collect(),
        }
    }

    /// Knot instants t_0 = 0, t_1, ..., t_k (one per waypoint).
    pub fn knot_times(&self) -> Vec<f64> {
        let mut t = vec![0.0];
        for d in self.durations() {
            t.push(t.last().unwrap() + d);
        }
        t
    }

    /// End time of the trajectory.
    pub fn end_time(&self) -> f64 {
        self.durations().iter().sum()
    }

    /// Checks every semantic rule of the problem format. `file` names the source in errors
    /// (use e.g. `"<memory>"` for problems built in code).
    pub fn validate(&self, file: &str) -> Result<(), InputError> {
        crate::model::validation::validate(self, file)
    }
}
