use clap::Parser;
use rgbt_label::cli::{self, Cli, Outcome};

fn main() -> anyhow::Result<()> {
    match cli::run(Cli::parse())? {
        Outcome::Done => Ok(()),
        Outcome::Gui { dataset, frame, user } => open_gui(dataset, frame, user),
    }
}

#[cfg(feature = "gui")]
fn open_gui(dataset: Option<std::path::PathBuf>, frame: Option<String>, user: Option<String>) -> anyhow::Result<()> {
    rgbt_label::app::run(dataset, frame, user)
}

#[cfg(not(feature = "gui"))]
fn open_gui(_dataset: Option<std::path::PathBuf>, _frame: Option<String>, _user: Option<String>) -> anyhow::Result<()> {
    anyhow::bail!("this build has no GUI (built with --no-default-features); use the info or synth commands")
}
