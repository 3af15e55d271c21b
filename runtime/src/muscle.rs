//! Hill-type muscles (van Soest & Bobbert): activation, contraction dynamics, steady state.
