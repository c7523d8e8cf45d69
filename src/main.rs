//! The `flipsnap` command: a thin layer over the library (all file I/O lives here).

mod cli;

fn main() {
    let code = cli::run();
    std::process::exit(code);
}
