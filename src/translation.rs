//! Translational pass (paper section V, eq. 18): minimum snap over degree-7 segments for a
//! (possibly partial) posture sequence.
//!
//! [`TranslationProgram::new`] precomputes everything that does not depend on the postures;
//! [`TranslationProgram::solve`] then solves one program:
//! - equality-only programs (and programs whose equality-only optimum already meets every
//!   inequality) with the fast path of [`crate::minsnap`];
//! - programs with active cones or inequalities with Clarabel ([`crate::conic`]).
//!
//! `postures[j] == None` leaves segment `j` unfixed: the *relaxation* of the search keeps every
//! posture-independent constraint and those of fixed segments, and drops the free-fall
//! constraint at a waypoint next to an unfixed segment and the attitude cones on unfixed
//! segments.

use crate::error::PlanError;
use crate::mode::Posture;
use crate::poly::Segment;
use crate::problem::Problem;

/// Which solver produced a translation.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Solver {
    /// Banded knot-derivative solve (equalities only).
    FastPath,
    /// Clarabel interior-point solve.
    Clarabel,
}

/// An optimal translational trajectory.
#[derive(Clone, Debug, PartialEq)]
pub struct Translation {
    /// One per problem segment, SI; `posture` is the fixed posture (`Plus` where unfixed).
    pub segments: Vec<Segment>,
    /// J, the snap cost of the problem format.
    pub cost: f64,
    /// Solver that produced the answer.
    pub solver: Solver,
}

/// Result of one translational solve.
#[derive(Clone, Debug, PartialEq)]
pub enum Outcome {
    /// Optimal trajectory.
    Solved(Translation),
    /// No trajectory meets the constraints (a certificate from the solver or conflicting
    /// equalities).
    Infeasible,
}

/// The translational program of one problem, ready to be solved for posture sequences.
#[derive(Clone, Debug)]
pub struct TranslationProgram {
    // filled in by the implementation
}

impl TranslationProgram {
    /// Precomputes the posture-independent parts. `problem` must be valid.
    pub fn new(problem: &Problem) -> Result<TranslationProgram, PlanError> {
        let _ = problem;
        todo!("translation program")
    }

    /// Number of segments.
    pub fn segment_count(&self) -> usize {
        todo!()
    }

    /// Solves the program for the (partial) posture sequence; one convex solve from the
    /// caller's point of view (count it as one `qp_solve`).
    pub fn solve(&self, postures: &[Option<Posture>]) -> Result<Outcome, PlanError> {
        let _ = postures;
        todo!()
    }

    /// Shorthand for a complete posture sequence.
    pub fn solve_fixed(&self, postures: &[Posture]) -> Result<Outcome, PlanError> {
        let p: Vec<Option<Posture>> = postures.iter().copied().map(Some).collect();
        self.solve(&p)
    }
}
