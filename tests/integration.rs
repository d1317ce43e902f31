//! End-to-end tests of the `crawler` binary.
