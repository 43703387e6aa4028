//! `emo-train table`: a sweep's runs as the paper's table 1 (Markdown on stdout and in
//! DIR/table.md, DIR/table.csv, DIR/table.png).

use std::io::Write as _;
use std::path::PathBuf;

use emo_train::sweep::table::gather;
use emo_train::write_atomic;

use super::CliError;

/// `emo-train table`'s arguments.
#[derive(clap::Args, Debug)]
pub struct TableArgs {
    /// The sweep's folder (or any folder of pipeline run folders, each tabled as its method
    /// and lambda).
    dir: PathBuf,
    /// Output prefix (default: DIR/table).
    #[arg(long)]
    out: Option<PathBuf>,
}

/// Runs `emo-train table`.
pub fn run(args: &TableArgs) -> Result<(), CliError> {
    let table = gather(&args.dir)?;
    let base = args.out.clone().unwrap_or_else(|| args.dir.join("table"));
    let with = |ext: &str| {
        let mut p = base.clone().into_os_string();
        p.push(ext);
        PathBuf::from(p)
    };
    let md = table.markdown();
    write_atomic(&with(".md"), md.as_bytes())?;
    write_atomic(&with(".csv"), table.csv().as_bytes())?;
    table.plot(&with(".png"))?;
    let text = format!(
        "{md}\nwrote {}, {} and {}\n",
        with(".md").display(),
        with(".csv").display(),
        with(".png").display()
    );
    // The files are written first: a reader that closes the pipe early (`| head`) loses
    // nothing, and is not an error.
    match std::io::stdout().write_all(text.as_bytes()) {
        Err(e) if e.kind() != std::io::ErrorKind::BrokenPipe => Err(e.into()),
        _ => Ok(()),
    }
}
