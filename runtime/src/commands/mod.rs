//! One module per `rgs` subcommand.

pub mod schema;
pub mod validate;
