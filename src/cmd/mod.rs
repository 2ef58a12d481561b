//! One module per subcommand: its flags (`Args`) and what it runs.

pub mod batch;
pub mod info;
pub mod observability;
pub mod process;
pub mod report;
pub mod simulate;
