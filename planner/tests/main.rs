//! The planner: behaviour on the paper's task, properties, and the references (scipy, an exact HMM forward step). One test binary; each file a module (the allocation test has its own binary: its counting allocator).

mod behaviour;
mod hmm_reference;
mod properties;
mod scipy_reference;
