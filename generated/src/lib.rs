//! Generated equations of motion.
