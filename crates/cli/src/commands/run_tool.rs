use crate::shell::Shell;
use analysis::ik::IkRun;
use osim::setup::{read_tool_setup, ToolSetup};
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct Args {
    /// An OpenSim `InverseDynamicsTool` or `InverseKinematicsTool` setup file, run unchanged
    /// (its paths resolved against the setup's folder).
    pub setup: PathBuf,
}

pub fn exec(args: Args, shell: &mut Shell) -> anyhow::Result<i32> {
    match read_tool_setup(&args.setup)? {
        ToolSetup::InverseDynamics(setup) => super::id::exec_setup(&setup, shell),
        ToolSetup::InverseKinematics(setup) => {
            let run = IkRun::from_setup(&setup, None, None, None)?;
            super::ik::execute(&run, shell)
        }
    }
}
