//! `stance bench`: per-call cost of generated (folded, runtime-parameter) and generic
//! dynamics of the reference model, measured in one run, with ratios.

use stance_generated::mclean2003::{Folded, Param, NQ, NSEGMENT};
use stance_model::Model;
use stance_runtime::{Dynamics, GenericDynamics};
use std::hint::black_box;
use std::time::Instant;

const REFERENCE: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/model/mclean2003.yaml");

/// Nanoseconds per call of `f`, from as many calls as fit in `seconds`.
fn time_per_call(seconds: f64, mut f: impl FnMut()) -> f64 {
    let mut calls = 16u64;
    loop {
        let start = Instant::now();
        for _ in 0..calls {
            f();
        }
        let elapsed = start.elapsed().as_secs_f64();
        if elapsed >= seconds || calls > (1 << 34) {
            return elapsed * 1e9 / calls as f64;
        }
        calls = (calls as f64 * (1.2 * seconds / elapsed.max(1e-6)).min(100.0)).ceil() as u64;
    }
}

/// A fixed, plausible state: every coordinate and speed nonzero, some wrenches.
/// Shared with the criterion benchmarks so both measure the same call.
pub struct Inputs {
    pub q: [f64; NQ],
    pub u: [f64; NQ],
    pub tau: [f64; NQ],
    pub w: [f64; 6 * NSEGMENT],
    /// Accelerations for the reaction-load call.
    pub qdd: [f64; NQ],
}

pub fn inputs() -> Inputs {
    Inputs {
        q: std::array::from_fn(|i| 0.05 + 0.03 * i as f64),
        u: std::array::from_fn(|i| 0.4 - 0.07 * i as f64),
        tau: std::array::from_fn(|i| 3.0 * (i as f64).sin()),
        w: std::array::from_fn(|i| 10.0 * (i as f64).cos()),
        qdd: std::array::from_fn(|i| 0.5 * (i as f64).cos()),
    }
}

/// (mass matrix, forward dynamics, reaction loads) in ns per call.
fn measure<D: Dynamics>(d: &D, seconds: f64) -> [f64; 3] {
    let s = inputs();
    let mut ws = d.workspace();
    let mut m = vec![0.0; NQ * NQ];
    let mut qdd = vec![0.0; NQ];
    let mut loads = vec![0.0; 6 * NSEGMENT];
    let mass = time_per_call(seconds, || {
        d.mass_matrix(&mut ws, black_box(&s.q), black_box(&mut m))
    });
    let fd = time_per_call(seconds, || {
        d.forward_dynamics(
            &mut ws,
            black_box(&s.q),
            &s.u,
            &s.tau,
            &s.w,
            black_box(&mut qdd),
        )
    });
    let rl = time_per_call(seconds, || {
        d.reaction_loads(
            &mut ws,
            black_box(&s.q),
            &s.u,
            &qdd,
            &s.w,
            black_box(&mut loads),
        )
    });
    [mass, fd, rl]
}

pub fn run(seconds: f64) -> Result<(), String> {
    if !(seconds > 0.0 && seconds.is_finite()) {
        return Err(format!(
            "--seconds must be a positive number, got {seconds}"
        ));
    }
    let model = Model::load(REFERENCE).map_err(|e| e.to_string())?;
    let report = stance_codegen::generate(&model).report;
    let param = Param::new(&model)?;
    let generic = GenericDynamics::new(model.clone());
    println!(
        "model '{}': {} DOF, {} segments; {seconds} s per measurement, one thread",
        model.name,
        model.nq(),
        model.segments.len()
    );
    let folded_t = measure(&Folded, seconds);
    let param_t = measure(&param, seconds);
    let generic_t = measure(&generic, seconds);
    println!(
        "\n{:<18} {:>14} {:>14} {:>14} {:>16} {:>16}",
        "function", "folded ns", "param ns", "generic ns", "generic/folded", "param/folded"
    );
    for (k, name) in ["mass_matrix", "forward_dynamics", "reaction_loads"]
        .iter()
        .enumerate()
    {
        println!(
            "{:<18} {:>14.1} {:>14.1} {:>14.1} {:>15.1}x {:>15.2}x",
            name,
            folded_t[k],
            param_t[k],
            generic_t[k],
            generic_t[k] / folded_t[k],
            param_t[k] / folded_t[k]
        );
    }
    println!("\noperation counts of the generated functions:");
    for r in report {
        println!("  {:?}::{}: {}", r.variant, r.name, r.ops);
    }
    Ok(())
}
