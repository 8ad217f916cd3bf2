/work/main/ci-checks/nostd/target/release/deps/madrc_nostd_check-937f66699134c326.d: src/lib.rs

/work/main/ci-checks/nostd/target/release/deps/libmadrc_nostd_check-937f66699134c326.a: src/lib.rs

src/lib.rs:
