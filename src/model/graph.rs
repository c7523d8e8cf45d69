//! The mode graph of the bidirectional quadrotor (paper section IV-D, Fig. 2).
//!
//! Nodes are the four modes {+N, -N, +S, -S}. Directed edges are the guards with their resets:
//! - a *posture flip* within one chart, guard F = 0 (i.e. `r'' = -g e3`, eq. 5), identity reset;
//! - a *chart switch* within one posture, guard (13) for N -> S and (14) for S -> N, yaw reset
//!   (16) `psi_S = psi_N + 2 atan2(a, b)`.
//!
//! No edge joins two modes that differ in both posture and chart: a flip and a chart switch
//! never happen at the same instant. [`validate_walk`] checks that a mode sequence is a walk
//! of the graph; the mode changes of a planned trajectory are extracted by the flatness stage
//! (`flatness::walk`), so this module knows nothing of trajectories.

use crate::model::mode::{Chart, Mode, Posture};
use petgraph::Direction;
use petgraph::graphmap::DiGraphMap;
use std::fmt;

/// A guard of the mode graph, with the reset it triggers.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub(crate) enum Guard {
    /// Posture flip: guard F = 0 (free fall, `r'' = -g e3`); identity reset.
    FreeFall,
    /// Chart switch N -> S: guard (13), `e3 . F/|F| = -eta alpha`; yaw reset (16).
    NorthToSouth,
    /// Chart switch S -> N: guard (14), `e3 . F/|F| = eta alpha`; inverse of reset (16).
    SouthToNorth,
}

/// The directed mode graph (petgraph `DiGraphMap`).
#[derive(Clone, Debug)]
pub(crate) struct ModeGraph {
    graph: DiGraphMap<Mode, Guard>,
}

impl Default for ModeGraph {
    fn default() -> Self {
        ModeGraph::new()
    }
}

impl ModeGraph {
    /// Builds the graph of section IV-D: 4 nodes, 8 directed edges.
    pub(crate) fn new() -> ModeGraph {
        let mut graph = DiGraphMap::new();
        for m in Mode::ALL {
            graph.add_node(m);
        }
        for a in Mode::ALL {
            for b in Mode::ALL {
                if a.chart == b.chart && a.posture != b.posture {
                    graph.add_edge(a, b, Guard::FreeFall);
                } else if a.posture == b.posture && a.chart != b.chart {
                    let g = if a.chart == Chart::N {
                        Guard::NorthToSouth
                    } else {
                        Guard::SouthToNorth
                    };
                    graph.add_edge(a, b, g);
                }
            }
        }
        ModeGraph { graph }
    }

    /// The guard of the edge `a -> b`, if any.
    pub(crate) fn guard(&self, a: Mode, b: Mode) -> Option<Guard> {
        self.graph.edge_weight(a, b).copied()
    }

    /// Number of directed edges.
    #[cfg(test)]
    pub(crate) fn edge_count(&self) -> usize {
        self.graph.edge_count()
    }

    /// Successors of `m` (modes reachable through one guard), in the order +N, -N, +S, -S.
    #[cfg(test)]
    pub(crate) fn successors(&self, m: Mode) -> Vec<Mode> {
        let mut v: Vec<Mode> = self
            .graph
            .neighbors_directed(m, Direction::Outgoing)
            .collect();
        v.sort();
        v
    }

    /// The postures a segment may take after a segment flown in posture `p`, in the search's
    /// branching order (`+` before `-`): `p` itself (no guard) and every posture reachable
    /// from `p` through a [`Guard::FreeFall`] edge (in either chart; the chart is assigned
    /// after the translation, section V).
    pub(crate) fn posture_successors(&self, p: Posture) -> Vec<Posture> {
        let mut v = vec![p];
        for chart in [Chart::N, Chart::S] {
            let m = Mode { posture: p, chart };
            for s in self.graph.neighbors_directed(m, Direction::Outgoing) {
                if self.guard(m, s) == Some(Guard::FreeFall) && !v.contains(&s.posture) {
                    v.push(s.posture);
                }
            }
        }
        v.sort();
        v
    }
}

/// Why a mode sequence is not a walk of the mode graph.
#[derive(Clone, Debug, PartialEq)]
pub(crate) enum WalkError {
    /// Consecutive modes `from` and `to` (at position `index` of the sequence) are not joined
    /// by an edge.
    NoEdge {
        /// Position of `to` in the sequence.
        index: usize,
        /// Mode before.
        from: Mode,
        /// Mode after.
        to: Mode,
    },
    /// A posture flip and a chart switch at the same instant `time`.
    Simultaneous {
        /// s.
        time: f64,
    },
    /// The trajectory's records are inconsistent (e.g. no chart interval, or a switch
    /// waypoint where the posture does not change).
    Inconsistent(String),
}

impl fmt::Display for WalkError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            WalkError::NoEdge { index, from, to } => {
                write!(
                    f,
                    "mode change {from} -> {to} at position {index} is not an edge of the mode graph"
                )
            }
            WalkError::Simultaneous { time } => {
                write!(
                    f,
                    "posture flip and chart switch at the same instant t = {time}"
                )
            }
            WalkError::Inconsistent(s) => write!(f, "inconsistent trajectory: {s}"),
        }
    }
}

impl std::error::Error for WalkError {}

/// Checks that `modes` (e.g. the sampled modes of a trajectory) is a walk of `graph`: every
/// pair of consecutive *distinct* modes is joined by an edge (repeats are dwelling in a mode).
pub(crate) fn validate_walk(graph: &ModeGraph, modes: &[Mode]) -> Result<(), WalkError> {
    for (i, w) in modes.windows(2).enumerate() {
        if w[0] != w[1] && graph.guard(w[0], w[1]).is_none() {
            return Err(WalkError::NoEdge {
                index: i + 1,
                from: w[0],
                to: w[1],
            });
        }
    }
    Ok(())
}

/// Two event instants closer than this (s) count as the same instant.
pub(crate) const SAME_INSTANT: f64 = 1e-9;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn graph_has_the_eight_guards_of_section_iv_d() {
        let g = ModeGraph::new();
        assert_eq!(g.edge_count(), 8);
        for a in Mode::ALL {
            for b in Mode::ALL {
                let flip = a.chart == b.chart && a.posture != b.posture;
                let chart = a.posture == b.posture && a.chart != b.chart;
                assert_eq!(g.guard(a, b).is_some(), flip || chart, "{a} -> {b}");
                if flip {
                    assert_eq!(g.guard(a, b), Some(Guard::FreeFall));
                }
            }
            assert_eq!(g.successors(a).len(), 2);
        }
        assert_eq!(
            g.posture_successors(Posture::Plus),
            vec![Posture::Plus, Posture::Minus]
        );
        assert_eq!(
            g.posture_successors(Posture::Minus),
            vec![Posture::Plus, Posture::Minus]
        );
    }

    #[test]
    fn diagonal_changes_are_not_walks() {
        let g = ModeGraph::new();
        let [pn, mn, ps, ms] = Mode::ALL;
        assert!(validate_walk(&g, &[pn, pn, mn, mn, ms, ps, pn]).is_ok());
        assert_eq!(
            validate_walk(&g, &[pn, pn, ms]),
            Err(WalkError::NoEdge {
                index: 2,
                from: pn,
                to: ms
            })
        );
        assert!(validate_walk(&g, &[mn, ps]).is_err());
    }
}
