//! What `stance bench` and the criterion benchmarks measure: the per-call cost of the
//! dynamics and of their derivatives, the cost of whole simulations (ns per right-hand side, steps, time per 200 ms
//! simulation, simulations per second on one and on all threads), and the fixed inputs
//! and plausible heel strike ([`bench_case`]) that they and the tests share.

use stance_generated::mclean2003::{Folded, NQ, NSEGMENT};
use stance_model::Model;
use stance_runtime::config::{Controls, RunConfig};
use stance_runtime::rhs::Rhs;
use stance_runtime::simulate::{initial_state, Simulator, Trajectory};
use stance_runtime::{Dynamics, Integrator, Stats, Tolerances};
use std::hint::black_box;
use std::time::{Duration, Instant};

/// Nanoseconds per call of `f`, from as many calls as fit in `seconds`.
pub fn time_per_call(seconds: f64, mut f: impl FnMut()) -> f64 {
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

/// Relative and absolute tolerance of the simulation benchmarks: the loosest that
/// passes the convergence check of `tests/simulation_checks.rs` (peaks of vertical
/// GRF and of the three knee loads change by less than 0.1 % when the tolerance is
/// halved, then halved again) for [`bench_case`] and for each of 100 random
/// perturbations of it (`tolerance_scan` there: rel 1e-5 failed once, 2e-5 ten
/// times). `RunConfig::new` should default to it.
pub const SIM_TOLERANCES: (f64, f64) = (5e-6, 5e-8);

/// A plausible heel-strike case of the reference model for benchmarks and tests,
/// until fitted data exist: coordinates `q` and speeds `u` (SI units, model order)
/// and a run configuration (200 ms, constant stimulation per group, pelvis wobbling
/// mass 40 kN/m and 800 N s/m per axis). `pelvis_tz` is 1 m; the run moves the model
/// down so that its lowest contact point is on the floor.
pub struct BenchCase {
    pub q: Vec<f64>,
    pub u: Vec<f64>,
    pub cfg: RunConfig,
}

/// Stimulation per control group name; groups not listed get [`OTHER_STIMULATION`].
pub const STIMULATION: [(&str, f64); 8] = [
    ("iliopsoas", 0.1),
    ("hip_extensors", 0.5),
    ("hip_adductors", 0.3),
    ("hip_abductors", 0.5),
    ("rectus_femoris", 0.1),
    ("vasti", 0.35),
    ("hamstrings", 0.3),
    ("plantar_flexors", 0.4),
];
pub const OTHER_STIMULATION: f64 = 0.2;

/// The [`BenchCase`] sample for `model` (which needs the reference model's
/// coordinate names and at least one wobbling mass).
pub fn bench_case(model: &Model) -> Result<BenchCase, String> {
    let n = model.nq();
    let (mut q, mut u) = (vec![0.0; n], vec![0.0; n]);
    let deg = std::f64::consts::PI / 180.0;
    let set = |v: &mut Vec<f64>, name: &str, x: f64| -> Result<(), String> {
        let i = model
            .coordinate_index(name)
            .ok_or_else(|| format!("model '{}' has no coordinate '{name}'", model.name))?;
        v[i] = x;
        Ok(())
    };
    for (name, x) in [
        ("pelvis_tz", 1.0),
        ("pelvis_somersault", -10.0 * deg),
        ("pelvis_twist", 10.0 * deg),
        ("hip_flexion", 35.0 * deg),
        ("hip_adduction", -10.0 * deg),
        ("knee_extension", -25.0 * deg),
    ] {
        set(&mut q, name, x)?;
    }
    for (name, x) in [
        ("pelvis_ty", 3.5),
        ("pelvis_tz", -0.4),
        ("hip_flexion", -150.0 * deg),
        ("knee_extension", -250.0 * deg),
    ] {
        set(&mut u, name, x)?;
    }
    let mut cfg = RunConfig::new(model, OTHER_STIMULATION);
    cfg.controls = Controls {
        values: model
            .groups
            .iter()
            .map(|g| {
                let s = STIMULATION
                    .iter()
                    .find(|(name, _)| name == g)
                    .map_or(OTHER_STIMULATION, |&(_, s)| s);
                [s; 5]
            })
            .collect(),
    };
    let pelvis = cfg
        .wobbling
        .first_mut()
        .ok_or_else(|| format!("model '{}' has no wobbling mass", model.name))?;
    *pelvis = ([40000.0; 3], [800.0; 3]);
    Ok(BenchCase { q, u, cfg })
}

/// (mass matrix, forward dynamics, reaction loads) in ns per call.
pub fn measure<D: Dynamics>(d: &D, seconds: f64) -> [f64; 3] {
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

/// `forward_dynamics_derivatives` (accelerations and their derivatives with respect to
/// the coordinates and the speeds) in ns per call, at the state of [`inputs`].
pub fn measure_derivatives<D: Dynamics>(d: &D, seconds: f64) -> f64 {
    let s = inputs();
    let mut ws = d.workspace();
    let mut qdd = vec![0.0; NQ];
    let (mut dq, mut du) = (vec![0.0; NQ * NQ], vec![0.0; NQ * NQ]);
    time_per_call(seconds, || {
        d.forward_dynamics_derivatives(
            &mut ws,
            black_box(&s.q),
            &s.u,
            &s.tau,
            &s.w,
            &mut qdd,
            &mut dq,
            black_box(&mut du),
        )
    })
}

/// What [`simulation_cost`] measured.
#[derive(Debug, Clone, Copy)]
pub struct SimulationCost {
    /// ns per `Rhs::eval` at the state [`RHS_STATE_TIME`] into the run.
    pub rhs_ns: f64,
    /// Integrator work of one run.
    pub stats: Stats,
    /// ms per run on one thread.
    pub run_ms: f64,
    /// Simulations per second on one thread and on `threads` threads.
    pub per_second_1: f64,
    pub per_second_all: f64,
    pub threads: usize,
}

/// Time (s) of the mid-stance state at which the right-hand side is timed.
pub const RHS_STATE_TIME: f64 = 0.03;

/// The [`bench_case`] sample's configuration at [`SIM_TOLERANCES`].
pub fn bench_config(model: &Model) -> Result<(BenchCase, RunConfig), String> {
    let hs = bench_case(model)?;
    let mut cfg = hs.cfg.clone();
    cfg.method = stance_runtime::config::Method::DormandPrince;
    cfg.tolerances = Tolerances {
        max_steps: cfg.tolerances.max_steps,
        ..Tolerances::new(SIM_TOLERANCES.0, SIM_TOLERANCES.1)
    };
    Ok((hs, cfg))
}

/// Simulations completed per second by `threads` threads, each with its own
/// [`Simulator`] over the shared model and dynamics, running for `seconds`.
fn simulations_per_second<D: Dynamics>(
    model: &Model,
    dynamics: &D,
    hs: &BenchCase,
    cfg: &RunConfig,
    threads: usize,
    seconds: f64,
) -> Result<f64, String> {
    let start = Instant::now();
    let deadline = start + Duration::from_secs_f64(seconds);
    let counts: Vec<Result<usize, String>> = std::thread::scope(|scope| {
        let workers: Vec<_> = (0..threads)
            .map(|_| {
                scope.spawn(|| {
                    let mut sim = Simulator::new(model, dynamics);
                    let mut out = Trajectory::default();
                    let mut runs = 0;
                    while runs == 0 || Instant::now() < deadline {
                        sim.run(cfg, &hs.q, &hs.u, &mut out)
                            .map_err(|e| e.to_string())?;
                        runs += 1;
                    }
                    Ok(runs)
                })
            })
            .collect();
        workers
            .into_iter()
            .map(|w| {
                w.join()
                    .unwrap_or_else(|_| Err("a bench thread panicked".into()))
            })
            .collect()
    });
    let elapsed = start.elapsed().as_secs_f64();
    let mut total = 0;
    for c in counts {
        total += c?;
    }
    Ok(total as f64 / elapsed)
}

/// Measures whole simulations of `model` (the reference model) from heel strike `hs`
/// with `cfg` and the generated folded dynamics, `seconds` per measurement.
pub fn simulation_cost(
    model: &Model,
    seconds: f64,
    hs: &BenchCase,
    cfg: &RunConfig,
) -> Result<SimulationCost, String> {
    let dynamics = Folded;
    let cfg = cfg.clone();
    // A mid-stance state, foot loaded, for the right-hand-side timing.
    let mut rhs = Rhs::new(model, &dynamics);
    let mut y = vec![0.0; rhs.state_len()];
    initial_state(&mut rhs, &cfg, &hs.q, &hs.u, &mut y).map_err(|e| e.to_string())?;
    Integrator::new(y.len())
        .integrate(
            |t, y, dy| rhs.eval(&cfg, t, y, dy),
            0.0,
            RHS_STATE_TIME,
            &mut y,
            &cfg.tolerances,
            None,
            |_, _| {},
        )
        .map_err(|e| e.to_string())?;
    let mut dy = vec![0.0; y.len()];
    let rhs_ns = time_per_call(seconds, || {
        rhs.eval(&cfg, RHS_STATE_TIME, black_box(&y), black_box(&mut dy))
    });

    let mut sim = Simulator::new(model, &dynamics);
    let mut out = Trajectory::default();
    sim.run(&cfg, &hs.q, &hs.u, &mut out)
        .map_err(|e| e.to_string())?;
    let stats = out.stats;
    let mut failed = None;
    let run_ns = time_per_call(seconds, || {
        if let Err(e) = sim.run(&cfg, black_box(&hs.q), &hs.u, &mut out) {
            failed = Some(e.to_string());
        }
    });
    if let Some(e) = failed {
        return Err(e);
    }
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    let per_second_1 = simulations_per_second(model, &dynamics, hs, &cfg, 1, seconds)?;
    let per_second_all = simulations_per_second(model, &dynamics, hs, &cfg, threads, seconds)?;
    Ok(SimulationCost {
        rhs_ns,
        stats,
        run_ms: run_ns * 1e-6,
        per_second_1,
        per_second_all,
        threads,
    })
}
