//! The `proxypose` command line; everything lives in [`proxypose::cli`].

fn main() -> std::process::ExitCode {
    proxypose::cli::main()
}
