//! Symbolic multibody generator.
