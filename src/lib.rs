//! The `dme` launcher: the command-line interface, and the supervisor that starts one world
//! server and one robot process per robot (by re-executing itself with a hidden role
//! argument), collects their result, and cleans up their shared memory.

pub mod checkpoint;
pub mod choice_arg;
pub mod cmd;
pub mod episode;
pub mod launch;
pub mod loopback;
pub mod netns;
pub mod plot;
pub mod recording;
pub mod stats;
pub mod transport_args;

use clap::{CommandFactory, FromArgMatches, Parser, Subcommand};

/// Decentralized multi-robot exploration with deep reinforcement learning (DME-DRL), one
/// OS process per robot over iceoryx2 shared memory.
#[derive(Debug, Parser)]
#[command(name = "dme", version, about, long_about = None)]
pub struct Cli {
    /// What to do.
    #[command(subcommand)]
    pub command: Command,
}

/// The subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Run one exploration episode (world server + one process per robot) and print a
    /// summary; writes result.json, trajectory.csv and final.png.
    Explore(cmd::explore::ExploreArgs),
    /// Train DME-DRL or the raw-MADDPG baseline: world server, robot processes and the
    /// trainer process; writes metrics.csv, eval.csv and checkpoints.
    Train(cmd::train::TrainArgs),
    /// Reproduce the paper's experiments (distance per map and method, time to 95 %,
    /// NC/CC/LC communication, scaling with robots) as CSV, Markdown tables, PNG plots and
    /// a report.
    Eval(cmd::eval::EvalArgs),
    /// List, render and describe maps.
    #[command(subcommand)]
    Maps(cmd::maps::MapsCommand),
    /// Benchmarks (IPC latency and bandwidth, simulator throughput, trainer updates), each
    /// against a baseline measured in the same run.
    #[command(subcommand)]
    Bench(cmd::bench::BenchCommand),
    /// Join a run over Zenoh as one of its robots, from this host: `dme agent --connect
    /// tcp/ADDR:PORT --run-id ID --robot I` (the run was started with `dme explore
    /// --transport zenoh --listen tcp/ADDR:PORT --remote-robots I`, which prints this
    /// command).
    #[command(name = "agent")]
    Join(robot_agent::AgentArgs),
    /// Join a training run over Zenoh as its trainer, from this host: `dme trainer
    /// --connect tcp/ADDR:PORT --run-id ID --out DIR` (the run was started with `dme train
    /// --transport zenoh --listen tcp/ADDR:PORT --remote-trainer`, which prints this command).
    #[command(name = "trainer")]
    JoinTrainer(trainer::TrainerArgs),
    /// Role: the world server of a run (started by the launcher).
    #[command(name = "__server", hide = true)]
    Server(sim_server::ServerArgs),
    /// Role: one robot of a run (started by the launcher).
    #[command(name = "__agent", hide = true)]
    Agent(robot_agent::AgentArgs),
    /// Role: the trainer of a training run (started by the launcher).
    #[command(name = "__trainer", hide = true)]
    Trainer(trainer::TrainerArgs),
    /// Role: a peer process of `dme bench ipc`.
    #[command(name = "__bench-peer", hide = true)]
    BenchPeer(cmd::bench::ipc::BenchPeerArgs),
}

/// Parses the process's command line (exits with clap's message on an error or for help).
pub fn parse() -> Cli {
    parse_from(std::env::args_os()).unwrap_or_else(|e| e.exit())
}

/// Parses `args` (the program name first). The plans that `dme eval --help` lists after
/// its flags are generated (by building every suite's plan) only when help is asked for:
/// every role process parses a command line too, and generating them took about as long
/// as starting the process.
pub fn parse_from(
    args: impl IntoIterator<Item = impl Into<std::ffi::OsString>>,
) -> Result<Cli, clap::Error> {
    let args: Vec<std::ffi::OsString> = args.into_iter().map(Into::into).collect();
    let wants_help = args.iter().skip(1).any(|a| a == "--help" || a == "help");
    let mut command = Cli::command();
    if wants_help {
        command =
            command.mut_subcommand("eval", |eval| eval.after_long_help(cmd::eval::plan_help()));
    }
    let matches = command.try_get_matches_from(args)?;
    Cli::from_arg_matches(&matches)
}

/// Runs a parsed command line.
pub fn run(cli: Cli) -> anyhow::Result<()> {
    // iceoryx2 warns on stderr when it cleans up a node that died before writing its
    // details; keep such noise off the terminal unless IOX2_LOG_LEVEL asks for it.
    iceoryx2::prelude::set_log_level_from_env_or(iceoryx2::prelude::LogLevel::Error);
    // Zenoh logs nothing unless RUST_LOG asks for it (`RUST_LOG=zenoh=debug dme agent ...`
    // shows on stdout why a link across hosts does not come up; it also shows the secret).
    zenoh::try_init_log_from_env();
    match cli.command {
        Command::Explore(args) => cmd::explore::run(&args),
        Command::Train(args) => cmd::train::run(&args),
        Command::Eval(args) => cmd::eval::run(&args),
        Command::Trainer(args) => {
            launch::die_with_parent();
            trainer::run(&args)
        }
        Command::Maps(cmd) => cmd::maps::run(cmd),
        Command::Bench(cmd) => cmd::bench::run(cmd),
        Command::BenchPeer(args) => cmd::bench::ipc::peer(&args),
        Command::Server(args) => {
            launch::die_with_parent();
            sim_server::run(&args)
        }
        Command::Agent(args) => {
            launch::die_with_parent();
            robot_agent::run(&args)
        }
        Command::JoinTrainer(args) => {
            launch::check_run_id(&args.run_id)?;
            if args.connect.is_none() {
                anyhow::bail!(
                    "dme trainer joins a training run over zenoh: give the world server's endpoint with --connect tcp/ADDR:PORT and the output directory with --out DIR"
                );
            }
            trainer::run(&args)
        }
        Command::Join(args) => {
            launch::check_run_id(&args.run_id)?;
            if args.connect.is_none() {
                anyhow::bail!(
                    "dme agent joins a run over zenoh: give the world server's endpoint with --connect tcp/ADDR:PORT"
                );
            }
            robot_agent::run(&args)
        }
    }
}

#[cfg(test)]
mod parse_tests {
    use super::parse_from;

    #[test]
    fn eval_help_lists_the_suites_plans_and_other_commands_parse_without_them() {
        let help = parse_from(["dme", "eval", "--help"]).expect_err("help is shown");
        assert_eq!(help.kind(), clap::error::ErrorKind::DisplayHelp);
        let text = help.render().to_string();
        for suite in ["--suite paper:", "--suite real:", "--suite validation:"] {
            assert!(text.contains(suite), "{suite} missing from:\n{text}");
        }
        let cli = parse_from(["dme", "explore", "--robots", "3"]).expect("parses");
        assert!(matches!(cli.command, super::Command::Explore(_)));
    }
}
