use crate::shell::Shell;
use anyhow::Context;
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct Args {
    /// The OpenSim model (.osim, format 3.x or 4.x).
    pub model: PathBuf,
}

pub fn exec(args: Args, shell: &mut Shell) -> anyhow::Result<i32> {
    shell.status("Loading", args.model.display());
    let model = osim::model_reader::read_model(&args.model)
        .with_context(|| format!("failed to load model `{}`", args.model.display()))?;
    print!("{}", osim::model_reader::format_model_info(&model));
    Ok(0)
}
