//! The stance command line.
fn main() {}
