//! Links `dnaas` as a position-dependent executable (`-no-pie`). The binary is large (zenoh,
//! tokio, the planner), and as a PIE the loader must relocate every pointer in its read-only
//! data at each start: a few hundred page faults, about 1 ms of the ~20 ms a one-shot
//! `dnaas hash` takes (ARCHITECTURE.md, "Memory"). The other binaries are long-running
//! services or benchmarks and stay PIE.

fn main() {
    println!("cargo:rustc-link-arg-bin=dnaas=-no-pie");
}
