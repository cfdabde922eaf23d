//! `trompe`: the one command a user runs.
//!
//!   trompe serve                      the campus at http://127.0.0.1:8080/?token=...
//!   trompe serve --redis URL          the same, rendered by `trompe worker`s through Redis
//!   trompe worker --redis URL         a render worker process of a cluster
//!   trompe render --camera ... --out  a full-frame reference render
//!   trompe sky --out sky.png          the scene's sky map
//!   trompe sun --time ... --lat --lon where the sun is (NREL SPA)
//!   trompe import --elevation ... --out  real data (GeoTIFF, OSM) into a scene file
//!   trompe bench ...                  the benchmarks (`trompe-bench`, built beside this binary)
//!
//! Each subcommand is one module; this file only dispatches. The bench is
//! its own binary so that serving and rendering never link the GPU and
//! plotting libraries it measures with.

mod import;
mod render;
mod serve;
mod sky;
mod sun;
mod worker;

use anyhow::{Context, Result};
use clap::{Parser, Subcommand};
use std::os::unix::process::CommandExt;

#[derive(Parser)]
#[command(name = "trompe", version, about = "Trompe: a parallel impostor renderer for the web")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Serve the campus to browsers: web client and WebSocket on one port.
    Serve(Box<serve::ServeArgs>),
    /// Render jobs from a cluster's Redis queue for the gateways that share it.
    Worker(worker::WorkerArgs),
    /// Render one full reference frame of the scene from a camera.
    Render(render::RenderArgs),
    /// Measure: `--quick` or `--full` runs the whole suite (run time
    /// against error on the stored camera paths, against screen shipping);
    /// the subcommands run one part. `trompe bench --help` lists them.
    #[command(disable_help_flag = true)]
    Bench {
        /// The arguments of `trompe-bench`.
        #[arg(trailing_var_arg = true, allow_hyphen_values = true)]
        args: Vec<std::ffi::OsString>,
    },
    /// Where the sun is at a UTC time and place (NREL SPA).
    Sun(sun::SunArgs),
    /// Write the scene's sky map as a PNG (zenith at the top).
    Sky(sky::SkyArgs),
    /// Make a scene file from a GeoTIFF elevation model, an OpenStreetMap
    /// extract and an orthophoto, re-projected into UTM.
    Import(import::ImportArgs),
}

/// Runs `trompe-bench` from beside this binary in this process's place.
fn bench(args: Vec<std::ffi::OsString>) -> Result<()> {
    let exe = std::env::current_exe().context("finding this binary")?;
    let bench = exe.with_file_name("trompe-bench");
    anyhow::ensure!(bench.is_file(), "trompe bench runs {}, which is not built (cargo build --release -p trompe-bench)", bench.display());
    let e = std::process::Command::new(&bench).args(args).exec();
    Err(e).with_context(|| format!("running {}", bench.display()))
}

fn main() -> Result<()> {
    let cli = Cli::parse();
    if let Command::Bench { args } = cli.command {
        return bench(args);
    }
    trompe_gateway::cli::init_logging();
    match cli.command {
        Command::Serve(a) => serve::serve(*a),
        Command::Worker(a) => worker::worker(a),
        Command::Render(a) => render::render(a),
        Command::Sun(a) => sun::sun(a),
        Command::Sky(a) => sky::sky(a),
        Command::Import(a) => import::import(a),
        Command::Bench { .. } => unreachable!("dispatched above"),
    }
}
