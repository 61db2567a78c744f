//! The command line: build the FMUs, print a model description.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};

use segway_fmu::{fmus, package};

#[derive(Parser)]
#[command(version, about = "The Segway FMUs: pack them, and reproduce the paper")]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Subcommand)]
enum Command {
    /// Pack every FMU into <out>/<identifier>.fmu (the default command).
    Pack {
        /// Output folder.
        #[arg(long, default_value = "target/fmu")]
        out: PathBuf,
    },
    /// Print the generated modelDescription.xml of a model (SegwayPlant writes the committed root file).
    Description {
        /// Model identifier.
        #[arg(default_value = "SegwayPlant")]
        model: String,
    },
}

fn pack(out: &PathBuf) -> Result<(), String> {
    let exe = std::env::current_exe().map_err(|e| format!("cannot locate this program: {e}"))?;
    let binary = package::find_cdylib(&exe).ok_or_else(|| {
        format!("the FMU binary was not found beside {}; build it with `cargo build --release`", exe.display())
    })?;
    let written = package::pack_all(fmus::MODELS, &binary, out).map_err(|e| format!("packing failed: {e}"))?;
    for path in written {
        let size = std::fs::metadata(&path).map(|m| m.len()).unwrap_or(0);
        println!("wrote {} ({} KiB)", path.display(), size.div_ceil(1024));
    }
    Ok(())
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        None => pack(&PathBuf::from("target/fmu")),
        Some(Command::Pack { out }) => pack(&out),
        Some(Command::Description { model }) => match fmus::entry(&model) {
            Some(entry) => {
                print!("{}", (entry.description)());
                Ok(())
            }
            None => Err(format!("unknown model '{model}'; the models are {}", fmus::known())),
        },
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(message) => {
            eprintln!("error: {message}");
            ExitCode::FAILURE
        }
    }
}
