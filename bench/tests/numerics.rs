//! The numerics suite as a test: every case of `trompe bench numerics`
//! must pass ([`trompe_bench::numerics`]).

use trompe_bench::numerics::{self, Case};

fn check(cases: Vec<Case>) {
    println!("{}", numerics::markdown(&cases));
    let failed: Vec<&Case> = cases.iter().filter(|c| !c.pass).collect();
    assert!(failed.is_empty(), "failed: {failed:#?}");
}

#[test]
fn equations_at_their_edges() {
    check(numerics::equations::cases().unwrap());
}

#[test]
fn degenerate_views() {
    check(numerics::views::cases().unwrap());
}

#[test]
fn magnitudes() {
    check(numerics::magnitudes::cases().unwrap());
}

#[test]
fn rays_and_shadows() {
    check(numerics::shadows::cases().unwrap());
}

#[test]
fn determinism() {
    check(numerics::determinism::cases().unwrap());
}

#[test]
fn calibration_of_the_error_estimate() {
    let cal = numerics::calibration::calibrate(&Default::default()).unwrap();
    println!("{}", cal.markdown());
    check(cal.cases());
}
