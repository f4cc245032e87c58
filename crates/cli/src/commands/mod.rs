//! The subcommands.

mod bench;
mod convert;
mod id;
mod ik;
mod model_info;
mod muscles;
mod run_tool;
mod track;

use crate::shell::Shell;
use clap::Subcommand;

#[derive(Subcommand)]
pub enum Command {
    /// Inspect an OpenSim model.
    Model {
        #[command(subcommand)]
        command: ModelCommand,
    },
    /// Convert a C3D trial to OpenSim's .trc (markers) and .mot (force plates).
    Convert(convert::Args),
    /// Data-tracking simulation of a study (TOML): torque-driven stance tracking with contact
    /// calibration (2018 abstract), or OpenSim Moco's 2D walking tracking example.
    Track(track::TrackArgs),
    /// A predictive simulation of the 2022 paper from a finished tracking run: the named joints'
    /// net moments left free, the others tracked, the duration minimised (eq. 5–12).
    Predict(track::PredictArgs),
    /// The whole 2022 study: the tracking, the seven predictions (A, K, H, A-K, A-H, K-H,
    /// A-K-H free) and the tables of the paper's Figures 3–6 and 9; resumable.
    Study(track::StudyArgs),
    /// The built-in example: a generated sprinter tracks a synthetic stance from perturbed
    /// contact parameters and reports how far it recovers the known ones.
    Demo(track::DemoArgs),
    /// Speed figures of the kernels (inverse dynamics, Jacobians, paths, IK, collocation).
    Bench(bench::Args),
    /// Inverse dynamics: generalized forces from kinematics and external loads.
    Id(id::Args),
    /// Run an OpenSim InverseDynamicsTool or InverseKinematicsTool setup file unchanged.
    RunTool(run_tool::Args),
    /// Inverse kinematics: weighted marker least squares with coordinate tasks and bounds.
    Ik(ik::Args),
    /// Muscle curves, muscle–tendon geometry and its polynomial approximation.
    Muscles {
        #[command(subcommand)]
        command: muscles::MusclesCommand,
    },
}

#[derive(Subcommand)]
pub enum ModelCommand {
    /// Bodies, joints, coordinates, markers, contact geometry, muscles, actuators, mass.
    Info(model_info::Args),
}

/// Runs a subcommand; returns the process exit code.
pub fn exec(command: Command, shell: &mut Shell) -> anyhow::Result<i32> {
    match command {
        Command::Model {
            command: ModelCommand::Info(args),
        } => model_info::exec(args, shell),
        Command::Convert(args) => convert::exec(args, shell),
        Command::Ik(args) => ik::exec(args, shell),
        Command::Id(args) => id::exec(args, shell),
        Command::Bench(args) => bench::exec(args, shell),
        Command::Track(args) => track::exec_track(args, shell),
        Command::Predict(args) => track::exec_predict(args, shell),
        Command::Study(args) => track::exec_study(args, shell),
        Command::Demo(args) => track::exec_demo(args, shell),
        Command::RunTool(args) => run_tool::exec(args, shell),
        Command::Muscles { command } => muscles::exec(command, shell),
    }
}
