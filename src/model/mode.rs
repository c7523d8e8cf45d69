//! Hybrid modes of the bidirectional quadrotor (paper section IV-C, IV-D).
//!
//! A mode is a thrust *posture* (`+`: b3 along F, `-`: b3 against F, eq. 7) times a Hopf
//! *chart* (`N` or `S`, eqs. 8-11). The mode graph joins modes that a guard can connect:
//! a posture flip within one chart (guard F = 0, identity reset) and a chart switch within
//! one posture (guards 13/14, yaw reset 16).

use serde::{Deserialize, Serialize};
use std::fmt;

/// Thrust posture, eq. (7): `Plus` when b3 is parallel to F, `Minus` when antiparallel.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub enum Posture {
    /// `+`: b3 = F/|F|.
    #[serde(rename = "+")]
    Plus,
    /// `-`: b3 = -F/|F|.
    #[serde(rename = "-")]
    Minus,
}

impl Posture {
    /// eta of eq. (7): +1 or -1.
    pub fn eta(self) -> f64 {
        match self {
            Posture::Plus => 1.0,
            Posture::Minus => -1.0,
        }
    }
    /// The other posture.
    pub fn flipped(self) -> Posture {
        match self {
            Posture::Plus => Posture::Minus,
            Posture::Minus => Posture::Plus,
        }
    }
    /// `"+"` or `"-"`.
    pub fn symbol(self) -> &'static str {
        match self {
            Posture::Plus => "+",
            Posture::Minus => "-",
        }
    }
    /// Parses `"+"` or `"-"`.
    pub fn from_symbol(s: &str) -> Option<Posture> {
        match s {
            "+" => Some(Posture::Plus),
            "-" => Some(Posture::Minus),
            _ => None,
        }
    }
}

impl fmt::Display for Posture {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.symbol())
    }
}

/// Hopf-fibration yaw chart, eqs. (8)-(11): `N` is singular at b3 = -e3, `S` at b3 = +e3.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub enum Chart {
    /// North chart, eq. (10) (corrected in the errata).
    N,
    /// South chart, eq. (11).
    S,
}

impl Chart {
    /// `"N"` or `"S"`.
    pub fn symbol(self) -> &'static str {
        match self {
            Chart::N => "N",
            Chart::S => "S",
        }
    }
}

impl fmt::Display for Chart {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.symbol())
    }
}

/// One of the four hybrid modes {+N, -N, +S, -S}.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct Mode {
    /// Thrust posture.
    pub posture: Posture,
    /// Yaw chart.
    pub chart: Chart,
}

impl Mode {
    /// All four modes in the fixed order +N, -N, +S, -S.
    pub const ALL: [Mode; 4] = [
        Mode {
            posture: Posture::Plus,
            chart: Chart::N,
        },
        Mode {
            posture: Posture::Minus,
            chart: Chart::N,
        },
        Mode {
            posture: Posture::Plus,
            chart: Chart::S,
        },
        Mode {
            posture: Posture::Minus,
            chart: Chart::S,
        },
    ];
    /// Label such as `"+N"`.
    pub fn label(self) -> String {
        format!("{}{}", self.posture, self.chart)
    }
}

impl fmt::Display for Mode {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}{}", self.posture, self.chart)
    }
}

/// Formats a posture sequence as `"++--"`.
pub fn sequence_string(postures: &[Posture]) -> String {
    postures.iter().map(|p| p.symbol()).collect()
}
