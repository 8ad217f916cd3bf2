/work/main/ci-checks/nostd/target/release/deps/madrc_core-8c7b93915ab02212.d: /work/main/crates/madrc-core/src/lib.rs /work/main/crates/madrc-core/src/design.rs /work/main/crates/madrc-core/src/error.rs /work/main/crates/madrc-core/src/linalg.rs /work/main/crates/madrc-core/src/madrc.rs

/work/main/ci-checks/nostd/target/release/deps/libmadrc_core-8c7b93915ab02212.rlib: /work/main/crates/madrc-core/src/lib.rs /work/main/crates/madrc-core/src/design.rs /work/main/crates/madrc-core/src/error.rs /work/main/crates/madrc-core/src/linalg.rs /work/main/crates/madrc-core/src/madrc.rs

/work/main/ci-checks/nostd/target/release/deps/libmadrc_core-8c7b93915ab02212.rmeta: /work/main/crates/madrc-core/src/lib.rs /work/main/crates/madrc-core/src/design.rs /work/main/crates/madrc-core/src/error.rs /work/main/crates/madrc-core/src/linalg.rs /work/main/crates/madrc-core/src/madrc.rs

/work/main/crates/madrc-core/src/lib.rs:
/work/main/crates/madrc-core/src/design.rs:
/work/main/crates/madrc-core/src/error.rs:
/work/main/crates/madrc-core/src/linalg.rs:
/work/main/crates/madrc-core/src/madrc.rs:
