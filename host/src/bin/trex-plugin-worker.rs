//! A plugin worker process and nothing else: what an embedder names in
//! `RegistryOptions::worker` when its own executable does not serve as one.

fn main() -> std::process::ExitCode {
    trex_host::isolation::serve()
}
