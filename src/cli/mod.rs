//! Command-line front end: one file per subcommand, each a thin wrapper over the library.

pub mod prepare;
