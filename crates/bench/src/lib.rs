//! Benchmarks of the simulator (no library code): `benches/dem.rs`
//! (criterion: the segment kernel, the contact pass, a dense step),
//! `examples/bench_scenes.rs` (the standard scenes' particle-steps per
//! second, scripts/bench.sh) and `examples/fork_join_cost.rs` (the price
//! of one meeting of the step's threads).
