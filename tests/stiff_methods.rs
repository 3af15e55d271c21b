//! Rosenbrock-W (ROS34PW2 with the structured W-matrix of `stance_runtime::jacobian`)
//! against Dormand-Prince 5(4) on the bundled 200 ms sidestep (`data/sidestep`, the
//! generated runtime-parameter dynamics that `stance simulate` uses).
//!
//! `cargo test --release --test stiff_methods -- --ignored --nocapture` prints the
//! measurement tables (`STIFF_REPEATS` timed runs per row, default 20; `STIFF_SAMPLES`
//! perturbed heel strikes for the robustness check, default 40).

use stance::bundled;
use stance::io::HeelStrike;
use stance::simulation::load_inputs;
use stance_generated::mclean2003::Param;
use stance_model::Model;
use stance_runtime::alloc_count::{self, CountingAllocator};
use stance_runtime::config::{Method, RunConfig};
use stance_runtime::integrate::rosenbrock::Rosenbrock;
use stance_runtime::jacobian::StiffSolver;
use stance_runtime::rhs::Rhs;
use stance_runtime::simulate::{initial_state, Simulator, Trajectory};
use stance_runtime::Tolerances;
use std::time::Instant;

#[global_allocator]
static GLOBAL: CountingAllocator = CountingAllocator::new();

fn inputs() -> (Model, HeelStrike, RunConfig) {
    load_inputs(
        &bundled::model(),
        &bundled::sidestep_controls(),
        &bundled::sidestep_heelstrike(),
    )
    .unwrap()
}

const PEAK_NAMES: [&str; 4] = [
    "vertical GRF",
    "|anterior drawer|",
    "|varus/valgus|",
    "|int/ext rotation|",
];

/// Peak vertical GRF (N), and the peaks over the samples of |anterior drawer force|
/// (knee force y, N), |varus/valgus moment| (knee moment y, N m) and |internal/external
/// rotation moment| (knee moment z, N m): see `Trajectory::knee`.
fn peaks(out: &Trajectory) -> [f64; 4] {
    let peak = |k: usize| {
        out.knee
            .chunks(6)
            .map(|c| c[k].abs())
            .fold(0.0f64, f64::max)
    };
    [
        out.grf.chunks(3).map(|c| c[2]).fold(0.0f64, f64::max),
        peak(1),
        peak(4),
        peak(5),
    ]
}

/// Relative deviation of each peak from the reference's.
fn deviations(p: &[f64; 4], reference: &[f64; 4]) -> [f64; 4] {
    std::array::from_fn(|i| (p[i] - reference[i]).abs() / reference[i].abs())
}

fn worst(d: &[f64; 4]) -> f64 {
    d.iter().copied().fold(0.0, f64::max)
}

fn with(cfg: &RunConfig, method: Method, rel: f64, abs: f64) -> RunConfig {
    RunConfig {
        method,
        tolerances: Tolerances {
            max_steps: 5_000_000,
            ..Tolerances::new(rel, abs)
        },
        ..cfg.clone()
    }
}

/// The tight reference: Dormand-Prince at rel 1e-9, abs 1e-11.
fn reference(sim: &mut Simulator<'_, Param>, cfg: &RunConfig, heel: &HeelStrike) -> Trajectory {
    let mut out = Trajectory::default();
    sim.run(
        &with(cfg, Method::DormandPrince, 1e-9, 1e-11),
        &heel.q,
        &heel.u,
        &mut out,
    )
    .unwrap();
    out
}

/// RosenbrockW at its default tolerances and Dormand-Prince at its own agree on the
/// peaks within 0.5 %, and RosenbrockW needs far fewer right-hand sides.
#[test]
fn rosenbrock_w_agrees_with_dormand_prince_on_the_bundled_run() {
    let (model, heel, cfg) = inputs();
    let d = Param::new(&model).unwrap();
    let mut sim = Simulator::new(&model, &d);
    let mut dp = Trajectory::default();
    let mut rw = Trajectory::default();
    let dp_cfg = RunConfig {
        method: Method::DormandPrince,
        tolerances: Method::DormandPrince.tolerances(),
        ..cfg.clone()
    };
    let rw_cfg = RunConfig {
        method: Method::RosenbrockW,
        tolerances: Method::RosenbrockW.tolerances(),
        ..cfg.clone()
    };
    sim.run(&dp_cfg, &heel.q, &heel.u, &mut dp).unwrap();
    sim.run(&rw_cfg, &heel.q, &heel.u, &mut rw).unwrap();
    assert_eq!(rw.len(), 201);
    assert_eq!(rw.time, dp.time, "both land on the same output times");
    let (pd, pr) = (peaks(&dp), peaks(&rw));
    let dev = deviations(&pr, &pd);
    for k in 0..4 {
        println!(
            "{:20} DP5 {:10.4}  RosenbrockW {:10.4}  ({:.1e})",
            PEAK_NAMES[k], pd[k], pr[k], dev[k]
        );
        assert!(dev[k] < 5e-3, "{}: {} vs {}", PEAK_NAMES[k], pr[k], pd[k]);
    }
    // The whole trajectory is close too, not only the peaks.
    let fz_scale = pd[0];
    for (a, b) in rw.grf.iter().zip(&dp.grf) {
        assert!((a - b).abs() < 5e-3 * fz_scale, "GRF {a} vs {b}");
    }
    println!("DP5 {:?}\nRosenbrockW {:?}", dp.stats, rw.stats);
    assert!(
        2 * rw.stats.rhs_calls < dp.stats.rhs_calls,
        "RosenbrockW {:?} vs DP5 {:?}",
        rw.stats,
        dp.stats
    );
}

/// A RosenbrockW integration of the model (right-hand side, structured W-matrix and
/// integrator) does not touch the heap once set up.
#[test]
fn rosenbrock_w_integration_does_not_allocate() {
    let (model, heel, cfg) = inputs();
    let free = RunConfig {
        method: Method::RosenbrockW,
        tolerances: Method::RosenbrockW.tolerances(),
        duration: 0.05,
        ..cfg
    };
    let subtalar = model.coordinate_index("subtalar_inversion").unwrap();
    let locked = RunConfig {
        locked: vec![subtalar],
        ..free.clone()
    };
    for cfg in [free, locked] {
        integrate_without_allocating(&model, &heel, &cfg);
    }
}

fn integrate_without_allocating(model: &Model, heel: &HeelStrike, cfg: &RunConfig) {
    let d = Param::new(model).unwrap();
    let mut rhs = Rhs::new(model, &d);
    let mut y = vec![0.0; rhs.state_len()];
    initial_state(&mut rhs, cfg, &heel.q, &heel.u, &mut y).unwrap();
    let mut stiff = StiffSolver::new(model, &d);
    let mut integ = Rosenbrock::new(y.len());
    let mut outputs = 0;
    let before = alloc_count::allocations();
    let stats = integ
        .integrate(
            |t, y, dy| rhs.eval(cfg, t, y, dy),
            &mut stiff.bind(cfg),
            0.0,
            cfg.duration,
            &mut y,
            &cfg.tolerances,
            Some(cfg.output_dt),
            |_, _| outputs += 1,
        )
        .unwrap();
    let count = alloc_count::allocations() - before;
    assert_eq!(count, 0, "the integration allocated {count} times");
    let seen = alloc_count::allocations_during(|| drop(std::hint::black_box(vec![1u8; 16])));
    assert!(seen > 0, "the counting allocator is installed");
    assert_eq!(outputs, 51);
    assert!(
        stiff.jacobians() * stance_runtime::jacobian::JACOBIAN_REUSE >= stats.steps
            && stats.steps > 50,
        "{stats:?}"
    );
}

/// Thread CPU time, s (robust against other processes on a shared machine).
fn cpu_seconds() -> f64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime writes one timespec to a valid pointer.
    unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    ts.tv_sec as f64 + 1e-9 * ts.tv_nsec as f64
}

struct Row {
    label: String,
    out: Trajectory,
    jacobians: usize,
    wall: f64,
    cpu: f64,
}

/// Runs `cfg` `repeats` times; the fastest wall and CPU times (s).
fn timed(
    sim: &mut Simulator<'_, Param>,
    cfg: &RunConfig,
    heel: &HeelStrike,
    repeats: usize,
    label: String,
) -> Row {
    let mut out = Trajectory::default();
    let (mut wall, mut cpu) = (f64::INFINITY, f64::INFINITY);
    let mut jacobians = 0;
    for _ in 0..repeats.max(1) {
        let j0 = sim.stiff.jacobians();
        let (w0, c0) = (Instant::now(), cpu_seconds());
        sim.run(cfg, &heel.q, &heel.u, &mut out).unwrap();
        cpu = cpu.min(cpu_seconds() - c0);
        wall = wall.min(w0.elapsed().as_secs_f64());
        jacobians = sim.stiff.jacobians() - j0;
    }
    Row {
        label,
        out,
        jacobians,
        wall,
        cpu,
    }
}

fn env_usize(name: &str, default: usize) -> usize {
    std::env::var(name)
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(default)
}

/// The measurement: steps, rejections, right-hand-side calls, Jacobians and time per
/// 200 ms run (fastest of `STIFF_REPEATS`; the run includes recording the 201 outputs)
/// for both methods over a range of tolerances, with the deviation of the four peaks
/// from the rel 1e-9 Dormand-Prince reference; then the same check at RosenbrockW's
/// default tolerance for perturbed heel strikes.
#[test]
#[ignore = "a measurement (about 30 s in release), not a check"]
fn measure_methods() {
    let (model, heel, cfg) = inputs();
    let d = Param::new(&model).unwrap();
    let mut sim = Simulator::new(&model, &d);
    let repeats = env_usize("STIFF_REPEATS", 20);

    // Cost of the parts, at the state 40 ms into the run.
    {
        let mut rhs = Rhs::new(&model, &d);
        let mut y = vec![0.0; rhs.state_len()];
        let c = with(&cfg, Method::DormandPrince, 1e-8, 1e-10);
        initial_state(&mut rhs, &c, &heel.q, &heel.u, &mut y).unwrap();
        stance_runtime::Integrator::new(y.len())
            .integrate(
                |t, y, dy| rhs.eval(&c, t, y, dy),
                0.0,
                0.04,
                &mut y,
                &c.tolerances,
                None,
                |_, _| {},
            )
            .unwrap();
        let mut dy = vec![0.0; y.len()];
        let mut stiff = StiffSolver::new(&model, &d);
        let per_call = |n: usize, f: &mut dyn FnMut()| {
            let mut best = f64::INFINITY;
            for _ in 0..5 {
                let c0 = cpu_seconds();
                for _ in 0..n {
                    f();
                }
                best = best.min((cpu_seconds() - c0) / n as f64);
            }
            best * 1e6
        };
        let t_rhs = per_call(4000, &mut || {
            rhs.eval(&c, 0.04, std::hint::black_box(&y), &mut dy)
        });
        let t_jac = per_call(2000, &mut || {
            stiff.update_jacobian(&c, 0.04, std::hint::black_box(&y))
        });
        let t_fac = per_call(4000, &mut || stiff.factorize(std::hint::black_box(1e-4)));
        let mut r = dy.clone();
        let t_solve = per_call(4000, &mut || {
            stiff.solve_in_place(std::hint::black_box(&mut r))
        });
        let touching = stiff.weights().iter().filter(|w| w[2] > 0.0).count();
        println!(
            "cost per call (us, thread CPU) at t = 40 ms ({touching} elements in contact): \
             rhs {t_rhs:.2}, Jacobian {t_jac:.2}, factorisation {t_fac:.2}, solve {t_solve:.2}"
        );
    }

    let reference_out = reference(&mut sim, &cfg, &heel);
    let reference_peaks = peaks(&reference_out);
    println!(
        "reference (DP5 rel 1e-9, abs 1e-11): {:?}, peaks {:?}",
        reference_out.stats, reference_peaks
    );
    let mut rows = vec![];
    for rel in [1e-3, 3e-4, 1e-4, 1e-5, 1e-6] {
        let c = with(&cfg, Method::DormandPrince, rel, rel / 100.0);
        rows.push(timed(
            &mut sim,
            &c,
            &heel,
            repeats,
            format!("DP5     {rel:.0e} {:.0e}", rel / 100.0),
        ));
    }
    for rel in [2e-3, 1e-3, 5e-4, 3e-4, 2e-4, 1e-4, 5e-5, 3e-5, 1e-5] {
        let c = with(&cfg, Method::RosenbrockW, rel, rel / 100.0);
        rows.push(timed(
            &mut sim,
            &c,
            &heel,
            repeats,
            format!("ROS-W   {rel:.0e} {:.0e}", rel / 100.0),
        ));
    }
    let default = Method::RosenbrockW.tolerances();
    for (rel, abs) in [(5e-4, 5e-6), (default.rel, default.abs)] {
        for reuse in [1, 2, 5, 10] {
            sim.stiff.jacobian_reuse = reuse;
            let c = with(&cfg, Method::RosenbrockW, rel, abs);
            rows.push(timed(
                &mut sim,
                &c,
                &heel,
                repeats,
                format!("ROS-W/{reuse} {rel:.0e} {abs:.0e}"),
            ));
        }
    }
    sim.stiff.jacobian_reuse = stance_runtime::jacobian::JACOBIAN_REUSE;

    println!(
        "\n| method   rel   abs   | steps | rejected | rhs calls | Jacobians | wall ms | CPU ms | \
         dev GRF_z | dev drawer | dev varus | dev rot | worst   | <= 0.1 % |"
    );
    println!(
        "|----------------------|-------|----------|-----------|-----------|---------|--------|\
         -----------|------------|-----------|---------|---------|----------|"
    );
    for r in &rows {
        let dev = deviations(&peaks(&r.out), &reference_peaks);
        let s = r.out.stats;
        println!(
            "| {:20} | {:5} | {:8} | {:9} | {:9} | {:7.2} | {:6.2} | {:9.1e} | {:10.1e} | {:9.1e} | {:7.1e} | {:7.1e} | {:8} |",
            r.label,
            s.steps,
            s.rejected,
            s.rhs_calls,
            r.jacobians,
            r.wall * 1e3,
            r.cpu * 1e3,
            dev[0],
            dev[1],
            dev[2],
            dev[3],
            worst(&dev),
            if worst(&dev) <= 1e-3 { "yes" } else { "no" }
        );
    }
    println!("(ROS-W/k: one Jacobian per k steps; Jacobians: evaluations in one run)");

    // Robustness: perturbed heel strikes (angles +-5 deg, angular speeds +-50 deg/s,
    // pelvis speeds +-0.3 m/s, uniform), each against its own rel 1e-9 reference.
    use rand::{rngs::StdRng, Rng, SeedableRng};
    use stance_model::AxisKind;
    let samples = env_usize("STIFF_SAMPLES", 40);
    // (method, rel, abs, Jacobian reuse)
    let reuse = stance_runtime::jacobian::JACOBIAN_REUSE;
    let configs = [
        (Method::DormandPrince, 1e-6, 1e-8, reuse),
        (Method::DormandPrince, 1e-5, 1e-7, reuse),
        (Method::DormandPrince, 1e-4, 1e-6, reuse),
        (Method::RosenbrockW, 5e-4, 5e-6, reuse),
        (Method::RosenbrockW, 1e-4, 1e-6, reuse),
        (Method::RosenbrockW, 5e-5, 5e-7, reuse),
        (Method::RosenbrockW, 3e-5, 3e-7, 1),
        (Method::RosenbrockW, 3e-5, 3e-7, reuse),
        (Method::RosenbrockW, 1e-5, 1e-7, reuse),
    ];
    // Per config: beyond 0.1 %, worst deviation, rhs calls, CPU seconds.
    let mut tally = vec![(0usize, 0.0f64, 0usize, 0.0f64); configs.len()];
    let mut rng = StdRng::seed_from_u64(11);
    let wobbling: Vec<usize> = model.wobbling.iter().flat_map(|w| w.coordinates).collect();
    let mut out = Trajectory::default();
    let mut done = 0;
    for _ in 0..samples {
        let mut h = heel.clone();
        for (i, c) in model.coordinates.iter().enumerate() {
            if wobbling.contains(&i) {
                continue;
            }
            if c.kind == AxisKind::Revolute {
                h.q[i] += rng.gen_range(-5.0f64..5.0).to_radians();
                h.u[i] += rng.gen_range(-50.0f64..50.0).to_radians();
            } else {
                h.u[i] += rng.gen_range(-0.3..0.3);
            }
        }
        let p_ref = peaks(&reference(&mut sim, &cfg, &h));
        for (k, &(m, rel, abs, reuse)) in configs.iter().enumerate() {
            sim.stiff.jacobian_reuse = reuse;
            let c0 = cpu_seconds();
            sim.run(&with(&cfg, m, rel, abs), &h.q, &h.u, &mut out)
                .unwrap();
            let cpu = cpu_seconds() - c0;
            let devs = deviations(&peaks(&out), &p_ref);
            let dev = worst(&devs);
            if dev > 1e-3 {
                println!(
                    "  heel strike {done}, {m:?} rel {rel:.0e} reuse {reuse}: deviations {devs:?} (reference peaks {p_ref:?})"
                );
            }
            let t = &mut tally[k];
            t.0 += usize::from(dev > 1e-3);
            t.1 = t.1.max(dev);
            t.2 += out.stats.rhs_calls;
            t.3 += cpu;
        }
        done += 1;
    }
    println!("\n{done} perturbed heel strikes:");
    println!("| method   rel   abs   | beyond 0.1 % | worst   | mean rhs calls | mean CPU ms |");
    println!("|----------------------|--------------|---------|----------------|-------------|");
    for ((m, rel, abs, reuse), t) in configs.iter().zip(&tally) {
        println!(
            "| {:8} {rel:.0e} {abs:.0e} | {:>12} | {:7.1e} | {:14} | {:11.2} |",
            if *m == Method::DormandPrince {
                "DP5".to_string()
            } else {
                format!("ROS-W/{reuse}")
            },
            format!("{}/{done}", t.0),
            t.1,
            t.2 / done.max(1),
            t.3 / done.max(1) as f64 * 1e3
        );
    }
}
