//! The one integration-test binary (each test binary links polars, so there is one).
//! A counting global allocator lets the mutation test bound readers' memory.

mod alloc_count;
mod conformance;
mod cycles_stage;
mod dynamics_reference;
mod examples;
mod handrim_id;
mod id_stage;
mod ik;
mod ik_real;
mod kill_resume;
mod labels_real;
mod layering;
mod mutation;
mod opensim_crosscheck;
mod optimize_stage;
mod pipeline_cli;
mod preprocess;
mod pyarrow_readback;
mod real_data;
mod report_stage;
mod sim;
mod synth;
mod util;
mod validate_stage;
mod wheel_offsets_real;

#[global_allocator]
static ALLOC: alloc_count::Counting = alloc_count::Counting;
