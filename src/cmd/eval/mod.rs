//! `dme eval` (placeholder until the evaluation suite lands).

/// Arguments of `dme eval`.
#[derive(Debug, Clone, clap::Args)]
pub struct EvalArgs {}

/// Runs the evaluation suite.
pub fn run(_args: &EvalArgs) -> anyhow::Result<()> {
    anyhow::bail!("dme eval is not implemented yet")
}
