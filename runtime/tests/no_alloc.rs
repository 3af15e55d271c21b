//! Every `Dynamics` call of the generic implementation runs without touching the heap.

use stance_model::Model;
use stance_runtime::alloc_count::{allocations_during, CountingAllocator};
use stance_runtime::{Dynamics, GenericDynamics};

#[global_allocator]
static GLOBAL: CountingAllocator = CountingAllocator::new();

#[test]
fn calls_do_not_allocate() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../model/mclean2003.yaml");
    let dynamics = GenericDynamics::new(Model::load(path).expect("model loads"));
    let sizes = dynamics.sizes();
    let (n, s, c) = (sizes.nq, sizes.nsegment, sizes.ncontact);
    let mut ws = dynamics.workspace();
    let q: Vec<f64> = (0..n).map(|k| 0.1 * k as f64).collect();
    let u: Vec<f64> = (0..n).map(|k| 0.3 - 0.05 * k as f64).collect();
    let tau = vec![1.0; n];
    let wrenches = vec![2.0; 6 * s];
    let (mut m, mut out, mut loads) = (vec![0.0; n * n], vec![0.0; n], vec![0.0; 6 * s]);
    let (mut poses, mut pos, mut vel) = (vec![0.0; 12 * s], vec![0.0; 3 * c], vec![0.0; 3 * c]);
    let (mut dq, mut du) = (vec![0.0; n * n], vec![0.0; n * n]);
    let count = allocations_during(|| {
        dynamics.mass_matrix(&mut ws, &q, &mut m);
        dynamics.bias(&mut ws, &q, &u, &mut out);
        dynamics.forward_dynamics(&mut ws, &q, &u, &tau, &wrenches, &mut out);
        dynamics.reaction_loads(&mut ws, &q, &u, &out, &wrenches, &mut loads);
        dynamics.segment_poses(&mut ws, &q, &mut poses);
        dynamics.contact_points(&mut ws, &q, &u, &mut pos, &mut vel);
        let _ = dynamics.energy(&mut ws, &q, &u);
        // The central differences keep their shifted states in the workspace.
        dynamics.forward_dynamics_derivatives(
            &mut ws, &q, &u, &tau, &wrenches, &mut out, &mut dq, &mut du,
        );
    });
    assert_eq!(count, 0, "the dynamics allocated {count} times");
    assert!(out.iter().chain(&loads).chain(&dq).all(|x| x.is_finite()));
}

#[test]
fn the_counter_sees_allocations() {
    let count = allocations_during(|| drop(std::hint::black_box(vec![1u8; 64])));
    assert!(count >= 1);
}
