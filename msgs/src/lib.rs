//! The wire contract between railcosim's processes (DESIGN.md "Wire
//! contract"): serde types encoded with bincode 2, key expressions under
//! `railcosim/<run-id>/…`, one module per direction.
//!
//! Empty until the distributed co-simulation lands (issue "Distributed
//! co-simulation over Zenoh"): the in-process run passes the same values
//! through the `railcosim-coupling` traits.
