//! policy-host's integration tests in one test binary (one module per topic): the crate and
//! its dependencies are linked once, not once per file.

#[path = "../common/mod.rs"]
mod common;

mod bounded;
mod builtins;
mod dist;
mod hostile;
mod init_once;
mod peak;
mod python;
mod scaffold;
mod wit_versions;
