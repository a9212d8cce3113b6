//! The integration tests, as one test binary: one link instead of one per file keeps
//! the debug build small (a fresh CI disk ran out of space linking one binary a file) and
//! the suite quicker. Each file below is a module; run one with
//! `cargo test --test suite bad_input::`. `tests/data_paths.rs` stays its own binary
//! because it sets and removes `PHYSIONET_DIR`, which the others read.

mod common;

mod activation;
mod architecture;
mod bad_input;
mod cli_train;
mod config;
mod data_cache;
mod data_real_seta;
mod data_small;
mod disk_faults;
mod docs;
mod ensemble;
mod ext_ode_grud_init;
mod fast_math;
mod fuzz_long_format;
mod fuzz_meds_parquet;
mod gbdt;
mod gbdt_bad_input;
mod grud_fused;
mod long_format;
mod long_format_parquet;
mod long_format_physionet;
mod meds;
mod meds_bad_files;
mod model_cards;
mod model_files;
mod models_grud;
mod models_latent;
mod online;
mod online_trees;
mod per_time_labels;
mod ode_accuracy;
mod ode_adjoint;
mod ode_adjoint_models;
mod ode_errors;
mod ode_fused;
mod ode_grad;
mod ode_scaled;
mod ode_step_policy;
mod plots_decay;
mod rechecks;
mod report_html;
mod run_folders;
mod study;
mod summarize;
mod train_e2e;
mod tune;
