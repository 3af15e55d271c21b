//! `stance bench`: per-call cost of generated (folded, runtime-parameter) and generic
//! dynamics of the reference model and of their derivatives, measured in one run, with
//! ratios; then the cost of
//! whole simulations: the bundled sidestep with every integration method, with their time
//! relative to RosenbrockW, then the bench's own heel strike ([`crate::bench::bench_case`])
//! with each.

use crate::bench::{
    bench_config, measure, measure_derivatives, simulation_cost, BenchCase, SimulationCost,
    RHS_STATE_TIME,
};
use crate::{bundled, simulation};
use stance_generated::mclean2003::{Folded, Param};
use stance_model::Model;
use stance_runtime::config::{Method, RunConfig};
use stance_runtime::GenericDynamics;

pub fn run(seconds: f64) -> Result<(), String> {
    if !(seconds > 0.0 && seconds.is_finite()) {
        return Err(format!(
            "--seconds must be a positive number, got {seconds}"
        ));
    }
    let model = Model::load(bundled::model()).map_err(|e| e.to_string())?;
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
    // The derivatives: generated code against the generic dynamics' central differences
    // (4 NQ + 1 forward-dynamics calls), and each against its own forward dynamics.
    let derivatives = [
        measure_derivatives(&Folded, seconds),
        measure_derivatives(&param, seconds),
        measure_derivatives(&generic, seconds),
    ];
    println!(
        "{:<18} {:>14.1} {:>14.1} {:>14.1} {:>15.1}x {:>15.2}x",
        "derivatives",
        derivatives[0],
        derivatives[1],
        derivatives[2],
        derivatives[2] / derivatives[0],
        derivatives[1] / derivatives[0]
    );
    println!(
        "  (forward_dynamics_derivatives: qdd, d qdd/dq and d qdd/du; generic: central differences)\n  \
         derivatives / forward_dynamics: folded {:.1}x, param {:.1}x, generic {:.1}x",
        derivatives[0] / folded_t[1],
        derivatives[1] / param_t[1],
        derivatives[2] / generic_t[1]
    );
    println!("\noperation counts of the generated functions:");
    for r in report {
        println!("  {:?}::{}: {}", r.variant, r.name, r.ops);
    }
    simulation(&model, seconds)
}

/// The bundled sidestep (data/sidestep, the default of `stance simulate`) with every
/// method at its own tolerances, and the times relative to RosenbrockW (the structured
/// Jacobian, the default before the exact one) measured in this run; then the
/// [`bench_case`] sample with each method.
fn simulation(model: &Model, seconds: f64) -> Result<(), String> {
    let (_, bundled, bundled_cfg) = simulation::load_inputs(
        &bundled::model(),
        &bundled::sidestep_controls(),
        &bundled::sidestep_heelstrike(),
    )?;
    let bundled = BenchCase {
        q: bundled.q,
        u: bundled.u,
        cfg: bundled_cfg,
    };
    let with = |cfg: &RunConfig, method: Method| RunConfig {
        method,
        tolerances: method.tolerances(),
        ..cfg.clone()
    };
    let mut times = vec![];
    for method in METHODS {
        let cfg = with(&bundled.cfg, method);
        let c = simulation_report(model, seconds, "bundled sidestep", &bundled, &cfg)?;
        times.push((method, c.run_ms));
    }
    let reference = times
        .iter()
        .find(|(m, _)| *m == Method::RosenbrockW)
        .map_or(f64::NAN, |t| t.1);
    println!(
        "
bundled sidestep, time per simulation relative to RosenbrockW (this run):"
    );
    for (method, ms) in &times {
        let default = if *method == Method::default() {
            " (default)"
        } else {
            ""
        };
        println!(
            "  {:<14} {:>9.3} ms  {:>6.2}x faster{default}",
            format!("{method:?}"),
            ms,
            reference / ms
        );
    }
    let (hs, dp5) = bench_config(model)?;
    for method in [Method::Rosenbrock, Method::RosenbrockW] {
        simulation_report(
            model,
            seconds,
            "bench heel strike",
            &hs,
            &with(&dp5, method),
        )?;
    }
    simulation_report(model, seconds, "bench heel strike", &hs, &dp5)?;
    Ok(())
}

/// The methods `stance bench` compares, the default first.
const METHODS: [Method; 3] = [
    Method::Rosenbrock,
    Method::RosenbrockW,
    Method::DormandPrince,
];

fn simulation_report(
    model: &Model,
    seconds: f64,
    label: &str,
    hs: &BenchCase,
    cfg: &RunConfig,
) -> Result<SimulationCost, String> {
    let c = simulation_cost(model, seconds, hs, cfg)?;
    println!(
        "\nsimulation, {label} ({} ms, outputs every {} ms, generated folded dynamics, \
         {:?} at rel {:e}, abs {:e}):",
        cfg.duration * 1e3,
        cfg.output_dt * 1e3,
        cfg.method,
        cfg.tolerances.rel,
        cfg.tolerances.abs
    );
    println!(
        "  right-hand side:        {:>10.1} ns per Rhs::eval (state at {} ms)",
        c.rhs_ns,
        RHS_STATE_TIME * 1e3
    );
    println!(
        "  per simulation:         {:>10} steps, {} rejected, {} rhs calls",
        c.stats.steps, c.stats.rejected, c.stats.rhs_calls
    );
    println!(
        "  time per simulation:    {:>10.3} ms ({:.0} % in rhs calls)",
        c.run_ms,
        100.0 * c.rhs_ns * c.stats.rhs_calls as f64 * 1e-6 / c.run_ms
    );
    println!(
        "  simulations per second: {:>10.1} on 1 thread, {:.1} on {} threads ({:.2}x)",
        c.per_second_1,
        c.per_second_all,
        c.threads,
        c.per_second_all / c.per_second_1
    );
    Ok(c)
}
