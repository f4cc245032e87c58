//! The benchmark's problem solved for real: repeated solves in fresh processes are bit-identical
//! once the process is tuned as `sprintsim` tunes it.

use ocp::{HessianMode, IpoptSettings};

/// Set in the child processes of [`repeated_solves_in_separate_processes_are_bit_identical`].
const REPRODUCIBILITY_CHILD: &str = "BENCH_TEST_REPRODUCIBILITY_CHILD";

/// The benchmark's problem (this crate: 37-dof skeleton, muscles, contact-like parameters,
/// the 2022 paper's formulation, flipped Radau-3) at a small size with its parameters free, so
/// they couple every interval; MUMPS orders the KKT matrix with METIS (`mumps_pivot_order` 5:
/// Scotch's METIS layer in Debian's MUMPS), the ordering whose threads made iterates differ
/// from run to run; evaluation on two threads.
fn reproducibility_config() -> bench::BenchConfig {
    let mut ipopt = IpoptSettings::default();
    ipopt.set_int("mumps_pivot_order", 5);
    bench::BenchConfig {
        muscles: 14,
        parameters: 8,
        free_parameters: true,
        intervals: 12,
        degree: 3,
        iterations: 40,
        threads: 2,
        formulation: bench::Formulation::Paper,
        ipopt,
        hessian: HessianMode::LimitedMemory,
    }
}

/// Two solves of one problem in two fresh processes give the same iterates bit for bit: every
/// iteration's objective, primal and dual infeasibility and barrier parameter, compared as the
/// bits of the f64s. Each process orders the KKT matrix afresh, so an ordering that depends on
/// thread timing (Scotch's default of one thread per core) changes them; the default
/// `ocp::process::ProcessTuning::ordering_threads`, which each child applies at its start as
/// `sprintsim` does, pins it. The children get no `SCOTCH_PTHREAD_NUMBER` from this process, so
/// only that tuning can pin them.
#[test]
fn repeated_solves_in_separate_processes_are_bit_identical() {
    if std::env::var_os(REPRODUCIBILITY_CHILD).is_some() {
        ocp::process::tune_once(&ocp::process::ProcessTuning::default());
        let config = reproducibility_config();
        let mut lines = Vec::new();
        let mut sink = |i: &ocp::IterationInfo| {
            lines.push(format!(
                "iterate {} {:016x} {:016x} {:016x} {:016x} {}",
                i.iteration,
                i.objective.to_bits(),
                i.primal_infeasibility.to_bits(),
                i.dual_infeasibility.to_bits(),
                i.mu.to_bits(),
                i.restoration
            ))
        };
        let report = bench::run_benchmark(&config, &mut sink).unwrap();
        for l in &lines {
            println!("{l}");
        }
        println!("variables {}", report.variables);
        return;
    }
    let exe = std::env::current_exe().unwrap();
    let run = || {
        let out = std::process::Command::new(&exe)
            .args([
                "repeated_solves_in_separate_processes_are_bit_identical",
                "--exact",
                "--nocapture",
                "--test-threads",
                "1",
            ])
            .env(REPRODUCIBILITY_CHILD, "1")
            .env_remove("SCOTCH_PTHREAD_NUMBER")
            .output()
            .unwrap();
        let stdout = String::from_utf8_lossy(&out.stdout).to_string();
        assert!(
            out.status.success(),
            "child: {stdout}\n{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let lines: Vec<String> = stdout
            .lines()
            .filter(|l| l.starts_with("iterate ") || l.starts_with("variables "))
            .map(String::from)
            .collect();
        lines
    };
    let (a, b) = (run(), run());
    eprintln!("{}", a.last().map_or("", |l| l.as_str()));
    // The 40 iterations the benchmark runs, on a problem of a few thousand variables.
    assert_eq!(a.len(), 41, "{a:#?}");
    let variables: usize = a[40].strip_prefix("variables ").unwrap().parse().unwrap();
    assert!(variables > 2000, "{variables}");
    assert_ne!(
        a[0].split(' ').nth(2),
        a[39].split(' ').nth(2),
        "the objective moved"
    );
    if let Some(k) = (0..a.len().min(b.len())).find(|&k| a[k] != b[k]) {
        panic!("runs differ from line {k}:\n{}\n{}", a[k], b[k]);
    }
    assert_eq!(a, b);
}
