//! Truncated Taylor series (jets) for exact forward-mode derivatives through the flatness maps.
