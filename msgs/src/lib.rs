//! Message types and service names shared by every process of the pipeline.
//!
//! Empty for now: the fixed-size `#[repr(C)]`, `ZeroCopySend` payloads with versioned
//! `#[type_name]`s and the service-name prefix arrive with the multi-process pipeline
//! (DESIGN.md §2, §8). Nothing here pretends to exist before then.
#![forbid(unsafe_code)]
