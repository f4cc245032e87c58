//! `sprintsim bench`: speed figures of the kernels, on the 2022 paper's 37-DOF sprint model.
//! Speed is measured here, never in tests.

use crate::shell::Shell;
use anyhow::Context;
use std::path::PathBuf;

const SPRINT_MODEL: &str =
    "../shared/data/haralabidis2022_sprint/sprinter_hamner37dof_contact.osim";
const SPRINT_MOTION: &str = "../shared/data/haralabidis2022_sprint/study2_p02_s_01_lowIK.mot";

#[derive(clap::Args)]
pub struct Args {
    /// The 37-DOF model (default: the paper's sprinter in ../shared/data).
    #[arg(long, default_value = SPRINT_MODEL)]
    pub model: PathBuf,
    /// A motion of that model for the IK benchmark (default: the 0–10 m sprint IK).
    #[arg(long, default_value = SPRINT_MOTION)]
    pub motion: PathBuf,
    /// IPOPT iterations of the collocation benchmark (150 intervals × LGR-3, 92 muscles).
    #[arg(long, default_value_t = 10)]
    pub ocp_iterations: usize,
    /// Skip the muscle polynomial fit and its benchmark (the fit takes ~20 s).
    #[arg(long)]
    pub skip_polynomials: bool,
    /// IPOPT options for the collocation benchmark, `NAME=VALUE` (integer, number or text),
    /// e.g. `--ipopt mumps_pivot_order=5`.
    #[arg(long, value_name = "NAME=VALUE")]
    pub ipopt: Vec<String>,
    /// Interval count of the collocation benchmark.
    #[arg(long, default_value_t = 150)]
    pub intervals: usize,
    /// Muscles in the collocation benchmark (0: the torque-driven shape).
    #[arg(long, default_value_t = 92)]
    pub muscles: usize,
    /// Make the benchmark's 38 contact-like parameters design variables (the 2018 abstract's
    /// calibration); by default they are fixed, as the 2022 paper fixes its contact parameters.
    #[arg(long)]
    pub free_parameters: bool,
    /// Dynamics formulation of the collocation benchmark: `paper` (the 2022 paper's Table 1:
    /// linear defects, every nonlinear equation a path constraint at interval starts),
    /// `semi-implicit` (q̈ variables and inverse-dynamics residuals at every collocation point)
    /// or `implicit` (every ẋ a variable with a residual).
    #[arg(long, value_enum, default_value_t = Formulation::Paper)]
    pub formulation: Formulation,
    /// The collocation benchmark's Hessian: `limited-memory` (IPOPT's quasi-Newton update) or
    /// `exact` (the exact Hessian; one evaluation is timed too).
    #[arg(long, value_enum, default_value_t = Hessian::LimitedMemory)]
    pub hessian: Hessian,
    /// Also write the figures as JSON.
    #[arg(long)]
    pub json: Option<PathBuf>,
}

/// `--hessian` values (see [`ocp::HessianMode`]).
#[derive(Clone, Copy, Debug, clap::ValueEnum)]
pub enum Hessian {
    LimitedMemory,
    Exact,
}

/// `--formulation` values (see [`::bench::Formulation`]).
#[derive(Clone, Copy, Debug, clap::ValueEnum)]
pub enum Formulation {
    Paper,
    SemiImplicit,
    Implicit,
}

impl From<Formulation> for ::bench::Formulation {
    fn from(f: Formulation) -> Self {
        match f {
            Formulation::Paper => Self::Paper,
            Formulation::SemiImplicit => Self::SemiImplicit,
            Formulation::Implicit => Self::Implicit,
        }
    }
}

struct Figure {
    name: &'static str,
    value: f64,
    unit: &'static str,
    target: &'static str,
}

pub fn exec(args: Args, shell: &mut Shell) -> anyhow::Result<i32> {
    shell.status("Loading", args.model.display());
    let model = osim::model_reader::read_model(&args.model).with_context(|| {
        format!(
            "failed to load model `{}` (pass --model)",
            args.model.display()
        )
    })?;
    let mut figures = Vec::new();

    shell.status("Timing", "inverse dynamics (RNEA, f64)");
    let t = model::multibody::bench_inverse_dynamics(&model, 200_000);
    figures.push(Figure {
        name: "inverse dynamics f64 (best batch)",
        value: t.best * 1e6,
        unit: "µs",
        target: "≤ 2 µs",
    });
    figures.push(Figure {
        name: "inverse dynamics f64 (mean)",
        value: t.mean * 1e6,
        unit: "µs",
        target: "",
    });
    shell.status("Timing", "Jacobian of inverse dynamics w.r.t. (q, q̇)");
    let t = model::multibody::bench_inverse_dynamics_jacobian(&model, 2_000);
    figures.push(Figure {
        name: "ID Jacobian d(tau)/d(q, qdot) (best batch)",
        value: t.best * 1e6,
        unit: "µs",
        target: "≤ 150 µs",
    });
    figures.push(Figure {
        name: "ID Jacobian d(tau)/d(q, qdot) (mean)",
        value: t.mean * 1e6,
        unit: "µs",
        target: "",
    });

    let paths = model::path::MusclePaths::new(
        &model,
        None,
        &model::path::PathOptions {
            skip_unsupported: true,
        },
    )?;
    if !paths.paths.is_empty() {
        shell.status(
            "Timing",
            format!("exact paths of {} muscles", paths.paths.len()),
        );
        let s = model::path::bench_path_geometry(&model, &paths, 2_000);
        figures.push(Figure {
            name: "exact muscle paths, all muscles",
            value: s * 1e6,
            unit: "µs",
            target: "≤ 100 µs",
        });
    }
    let motion = osim::table::read_table(&args.motion).ok();
    if let (false, Some(motion), false) = (paths.paths.is_empty(), &motion, args.skip_polynomials) {
        shell.status(
            "Fitting",
            "muscle polynomials over the motion's range (once)",
        );
        let traj = analysis::motion::CoordinateTrajectory::from_table(&model, motion)?;
        let ranges = model::path::polynomial::ranges_covering_motion(&model, &traj.q, 0.1);
        let set = model::path::polynomial::fit_polynomials(
            &model,
            &paths,
            &ranges,
            &model::path::polynomial::PolynomialFitSettings::default(),
            "bench",
        )?;
        let muscles = model::muscle::degroote_muscles(
            &model,
            &model::muscle::DeGrooteSettings::haralabidis2022(),
        )?;
        let muscles: Vec<_> = set
            .muscles
            .iter()
            .filter_map(|p| muscles.iter().find(|m| m.name == p.muscle).cloned())
            .collect();
        let s = model::path::polynomial::bench_polynomial_muscles(&model, &set, &muscles, 20_000);
        figures.push(Figure {
            name: "muscle polynomials + Hill residuals with derivatives, per point",
            value: s * 1e6,
            unit: "µs",
            target: "≤ 50 µs",
        });
    }
    if let Some(motion) = &motion {
        shell.status("Timing", "inverse kinematics of 250 frames");
        let b = analysis::ik::bench_ik(&model, motion, 250, &analysis::ik::IkSettings::default())?;
        figures.push(Figure {
            name: "IK, 1 s at 250 Hz, all model markers",
            value: b.seconds,
            unit: "s",
            target: "< 1 s",
        });
    } else {
        shell.warn(format!(
            "no motion at `{}`: IK benchmark skipped",
            args.motion.display()
        ));
    }

    shell.status(
        "Timing",
        format!(
            "collocation: {} intervals × LGR-3, {} muscles, {:?} formulation, {} IPOPT iterations",
            args.intervals, args.muscles, args.formulation, args.ocp_iterations
        ),
    );
    let mut config = ::bench::BenchConfig {
        iterations: args.ocp_iterations,
        intervals: args.intervals,
        muscles: args.muscles,
        free_parameters: args.free_parameters,
        formulation: args.formulation.into(),
        hessian: match args.hessian {
            Hessian::LimitedMemory => ocp::HessianMode::LimitedMemory,
            Hessian::Exact => ocp::HessianMode::Exact,
        },
        ..Default::default()
    };
    for option in &args.ipopt {
        set_ipopt_option(&mut config.ipopt, option)?;
    }
    let mut sink = |info: &ocp::IterationInfo| {
        shell.progress(format!(
            "iter {:>4}  objective {:.6e}  inf_pr {:.2e}  inf_du {:.2e}  {:.1} s",
            info.iteration,
            info.objective,
            info.primal_infeasibility,
            info.dual_infeasibility,
            info.elapsed_s
        ))
    };
    let r = ::bench::run_benchmark(&config, &mut sink)?;
    figures.push(Figure {
        name: "OCP: variables",
        value: r.variables as f64,
        unit: "",
        target: "",
    });
    figures.push(Figure {
        name: "OCP: constraints",
        value: r.constraints as f64,
        unit: "",
        target: "",
    });
    figures.push(Figure {
        name: "OCP: Jacobian nonzeros",
        value: r.jacobian_nonzeros as f64,
        unit: "",
        target: "",
    });
    figures.push(Figure {
        name: "OCP: one Jacobian + gradient evaluation (wall)",
        value: r.jacobian_evaluation_s,
        unit: "s",
        target: "< 0.1 s",
    });
    figures.push(Figure {
        name: "OCP: one Jacobian + gradient evaluation (CPU, all threads)",
        value: r.jacobian_evaluation_cpu_s,
        unit: "s",
        target: "",
    });
    if r.hessian_nonzeros > 0 {
        figures.push(Figure {
            name: "OCP: exact Hessian nonzeros (lower triangle)",
            value: r.hessian_nonzeros as f64,
            unit: "",
            target: "",
        });
        figures.push(Figure {
            name: "OCP: one exact Hessian evaluation (wall)",
            value: r.hessian_evaluation_s,
            unit: "s",
            target: "",
        });
        figures.push(Figure {
            name: "OCP: one exact Hessian evaluation (CPU, all threads)",
            value: r.hessian_evaluation_cpu_s,
            unit: "s",
            target: "",
        });
    }
    if r.iterations > 0 && r.hessian_nonzeros > 0 {
        figures.push(Figure {
            name: "OCP: exact Hessian evaluation per iteration",
            value: r.hessian_per_iteration_s,
            unit: "s",
            target: "",
        });
    }
    if r.iterations > 0 {
        figures.push(Figure {
            name: "OCP: derivative evaluation per iteration",
            value: r.derivative_per_iteration_s,
            unit: "s",
            target: "< 0.1 s",
        });
        figures.push(Figure {
            name: "OCP: IPOPT's own work per iteration (wall)",
            value: r.ipopt_per_iteration_s,
            unit: "s",
            target: "",
        });
        figures.push(Figure {
            name: "OCP: IPOPT's own work per iteration (CPU, solving thread)",
            value: r.ipopt_cpu_per_iteration_s,
            unit: "s",
            target: "",
        });
        figures.push(Figure {
            name: "OCP: total per iteration (wall)",
            value: r.per_iteration_s,
            unit: "s",
            target: "≤ 1.15 s (10× below 11.5 s)",
        });
        figures.push(Figure {
            name: "OCP: total per iteration after iteration 0 (wall)",
            value: r.steady_per_iteration_s,
            unit: "s",
            target: "≤ 1.15 s",
        });
    }

    println!("{:<64} {:>12}  target", "benchmark", "figure");
    for f in &figures {
        println!("{:<64} {:>9.3} {:<3} {}", f.name, f.value, f.unit, f.target);
    }
    if let Some(path) = &args.json {
        let map: serde_json::Map<String, serde_json::Value> = figures
            .iter()
            .map(|f| {
                (
                    f.name.to_string(),
                    serde_json::json!({"value": f.value, "unit": f.unit}),
                )
            })
            .collect();
        atomic_file::write(path, serde_json::to_string_pretty(&map)?.as_bytes())
            .with_context(|| format!("failed to write `{}`", path.display()))?;
    }
    Ok(0)
}

/// `NAME=VALUE` → an IPOPT option: an integer, else a number, else text.
pub fn set_ipopt_option(settings: &mut ocp::IpoptSettings, option: &str) -> anyhow::Result<()> {
    let (name, value) = option
        .split_once('=')
        .ok_or_else(|| anyhow::anyhow!("IPOPT option `{option}` is not NAME=VALUE"))?;
    let (name, value) = (name.trim(), value.trim());
    if let Ok(i) = value.parse::<i32>() {
        settings.set_int(name, i);
    } else if let Ok(x) = value.parse::<f64>() {
        settings.set_num(name, x);
    } else {
        settings.set_str(name, value);
    }
    Ok(())
}
