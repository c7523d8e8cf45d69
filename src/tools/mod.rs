//! Tools around a finished plan: the rigid-body simulator with its tracking controllers
//! ([`sim`]) and the figures ([`plot`]).

pub mod plot;
pub mod sim;
