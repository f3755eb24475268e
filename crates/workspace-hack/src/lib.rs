//! No code: a dependency of `rgs` and `rgs-python` whose manifest turns on, in their own
//! builds, the features of shared dependencies that the workspace's test build turns on (see
//! Cargo.toml), so that those builds reuse the workspace's compiled dependencies.
