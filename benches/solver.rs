//! Criterion benchmarks of the numerical core.
fn main() {}
