//! Stiffness study of the stance simulation: numerical Jacobians of the right-hand side
//! at states along one stance phase, their eigenvalues and what they belong to, and the
//! cost of the explicit Dormand-Prince run at the converged tolerance.
//!
//! `cargo run --release --example stiffness`
//!
//! The state is the plausible heel strike of `stance::bench::bench_case`. The
//! Jacobian is by central differences of `Rhs::eval` (step 1e-7 max(1, |y_i|)); the
//! eigenvalues come from nalgebra's Schur decomposition; the states behind the largest
//! |lambda| are read from the eigenvector (inverse iteration) and confirmed by
//! switching physics off one part at a time (ablation) and recomputing the spectrum.

use nalgebra::{linalg::Schur, Complex, DMatrix, DVector};
use stance::bench::{bench_case, BenchCase, SIM_TOLERANCES};
use stance_generated::mclean2003::Folded;
use stance_model::Model;
use stance_runtime::config::RunConfig;
use stance_runtime::muscle::{contraction_velocity, muscle_length};
use stance_runtime::rhs::Rhs;
use stance_runtime::simulate::{initial_state, Simulator, Trajectory};
use stance_runtime::{Integrator, Tolerances};
use std::time::Instant;

const REFERENCE: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/model/mclean2003.yaml");
/// Times (s) of the states whose Jacobians are studied.
const TIMES: [f64; 4] = [0.005, 0.030, 0.060, 0.120];

fn state_names(model: &Model) -> Vec<String> {
    let q = model.coordinates.iter().map(|c| format!("q {}", c.name));
    let u = model.coordinates.iter().map(|c| format!("u {}", c.name));
    let a = model.muscles.iter().map(|m| format!("a {}", m.name));
    let l = model.muscles.iter().map(|m| format!("Lce {}", m.name));
    q.chain(u).chain(a).chain(l).collect()
}

/// Full states (time, y) at the output times of one run.
fn states(model: &Model, hs: &BenchCase, cfg: &RunConfig) -> Vec<(f64, Vec<f64>)> {
    let mut rhs = Rhs::new(model, &Folded);
    let mut y = vec![0.0; rhs.state_len()];
    initial_state(&mut rhs, cfg, &hs.q, &hs.u, &mut y).expect("initial state");
    let mut out = vec![];
    Integrator::new(y.len())
        .integrate(
            |t, y, dy| rhs.eval(cfg, t, y, dy),
            0.0,
            cfg.duration,
            &mut y,
            &cfg.tolerances,
            Some(cfg.output_dt),
            |t, y| out.push((t, y.to_vec())),
        )
        .expect("run");
    out
}

/// d f / d y by central differences.
fn jacobian(model: &Model, cfg: &RunConfig, t: f64, y: &[f64]) -> DMatrix<f64> {
    let mut rhs = Rhs::new(model, &Folded);
    let n = y.len();
    let (mut yp, mut fp, mut fm) = (y.to_vec(), vec![0.0; n], vec![0.0; n]);
    let mut j = DMatrix::zeros(n, n);
    for k in 0..n {
        let h = 1e-7 * y[k].abs().max(1.0);
        yp[k] = y[k] + h;
        rhs.eval(cfg, t, &yp, &mut fp);
        yp[k] = y[k] - h;
        rhs.eval(cfg, t, &yp, &mut fm);
        yp[k] = y[k];
        for i in 0..n {
            j[(i, k)] = (fp[i] - fm[i]) / (2.0 * h);
        }
    }
    j
}

/// Eigenvalues sorted by decreasing modulus (empty if the QR iteration does not converge).
fn spectrum(j: &DMatrix<f64>) -> Vec<Complex<f64>> {
    let Some(schur) = Schur::try_new(j.clone(), 1e-15, 100_000) else {
        return vec![];
    };
    let mut ev: Vec<Complex<f64>> = schur.complex_eigenvalues().iter().copied().collect();
    ev.sort_by(|a, b| b.norm().total_cmp(&a.norm()));
    ev
}

/// Normalised eigenvector of `j` for the eigenvalue near `lambda` (inverse iteration).
fn eigenvector(j: &DMatrix<f64>, lambda: Complex<f64>) -> DVector<Complex<f64>> {
    let n = j.nrows();
    let shift = lambda * Complex::new(1.0 + 1e-9, 1e-9);
    let a = DMatrix::from_fn(n, n, |r, c| {
        Complex::new(j[(r, c)], 0.0)
            - if r == c {
                shift
            } else {
                Complex::new(0.0, 0.0)
            }
    });
    let lu = a.lu();
    let mut x = DVector::from_element(n, Complex::new(1.0, 0.0));
    for _ in 0..4 {
        x = lu.solve(&x).expect("shifted matrix is regular");
        let norm = x.norm();
        x /= Complex::new(norm, 0.0);
    }
    x
}

/// The state components holding most of an eigenvector's weight.
fn dominant(names: &[String], x: &DVector<Complex<f64>>) -> String {
    let mut w: Vec<(f64, usize)> = x
        .iter()
        .enumerate()
        .map(|(i, c)| (c.norm_sqr(), i))
        .collect();
    w.sort_by(|a, b| b.0.total_cmp(&a.0));
    w.iter()
        .take(4)
        .filter(|(s, _)| *s > 0.02)
        .map(|(s, i)| format!("{} {:.0}%", names[*i], 100.0 * s))
        .collect::<Vec<_>>()
        .join(", ")
}

fn fmt(c: Complex<f64>) -> String {
    format!("{:10.1} {:+10.1}i", c.re, c.im)
}

fn main() {
    let model = Model::load(REFERENCE).expect("reference model");
    let hs = bench_case(&model).expect("sample");
    let mut cfg = hs.cfg.clone();
    cfg.tolerances = Tolerances {
        max_steps: 2_000_000,
        ..Tolerances::new(SIM_TOLERANCES.0, SIM_TOLERANCES.1)
    };
    let names = state_names(&model);
    let run = states(&model, &hs, &cfg);

    // Ablations: one part of the physics switched off in a copy of the model.
    let mut no_friction = model.clone();
    no_friction.contacts[0].friction_damping = 1e-3;
    let mut no_contact_damping = model.clone();
    no_contact_damping.contacts[0].damping = 0.0;
    let mut no_contact = model.clone();
    no_contact.contacts[0].damping = 0.0;
    no_contact.contacts[0].friction_damping = 1e-3;
    let mut cfg_no_wobble_damping = cfg.clone();
    for w in &mut cfg_no_wobble_damping.wobbling {
        w.1 = [0.0; 3];
    }

    println!(
        "Jacobian spectra (central differences of Rhs::eval, {} states)",
        names.len()
    );
    for &t in &TIMES {
        let (tk, y) = run
            .iter()
            .find(|(tk, _)| (tk - t).abs() < 1e-9)
            .expect("output time");
        let mut rhs = Rhs::new(&model, &Folded);
        let mut dy = vec![0.0; y.len()];
        rhs.eval(&cfg, *tk, y, &mut dy);
        let forces = &rhs.forces;
        let in_contact = rhs.pos.chunks(3).filter(|p| p[2] < 0.0).count();
        let sliding = (0..model.contact_points.len())
            .filter(|&i| {
                let f = &forces[3 * i..3 * i + 3];
                let v = &rhs.vel[3 * i..3 * i + 3];
                let b = model.contacts[0].friction_damping;
                f[2] > 0.0
                    && ((b * v[0]).abs() > f[0].abs() + 1e-9
                        || (b * v[1]).abs() > f[1].abs() + 1e-9)
            })
            .count();
        let min_act = y[2 * model.nq()..2 * model.nq() + model.muscles.len()]
            .iter()
            .fold(f64::INFINITY, |a, &b| a.min(b));
        println!(
            "\nt = {:.0} ms: GRF z {:.0} N, {in_contact} elements in contact ({sliding} with a saturated friction axis), min activation {min_act:.3}",
            tk * 1e3,
            rhs.grf[2]
        );
        let j = jacobian(&model, &cfg, *tk, y);
        let m = 2 * model.nq();
        let n = j.nrows();
        let blocks = [
            ("mechanical", 0, j.view((0, 0), (m, m)).into_owned()),
            ("muscle", m, j.view((m, m), (n - m, n - m)).into_owned()),
        ];
        let block_ev: Vec<Vec<Complex<f64>>> = blocks.iter().map(|b| spectrum(&b.2)).collect();
        let ev = spectrum(&j);
        for &l in ev.iter().take(6) {
            // Skip the conjugate of a pair already shown.
            if l.im < 0.0 && ev.iter().any(|m| (m - l.conj()).norm() < 1e-6 * l.norm()) {
                continue;
            }
            // The block (q, u or a, L_CE) with the nearest eigenvalue, and the states
            // of that block's eigenvector.
            let distance = |k: usize| {
                block_ev[k]
                    .iter()
                    .map(|&b| (b - l).norm())
                    .fold(f64::INFINITY, f64::min)
            };
            let k = if distance(0) <= distance(1) { 0 } else { 1 };
            let (label, offset, block) = &blocks[k];
            let x = eigenvector(block, l);
            println!(
                "  lambda {}  |lambda| {:9.1}  {label} block ({:.1}% off): {}",
                fmt(l),
                l.norm(),
                100.0 * distance(k) / l.norm(),
                dominant(&names[*offset..], &x)
            );
        }
        let largest_real = ev.iter().map(|l| l.re).fold(f64::NEG_INFINITY, f64::max);
        println!("  largest Re(lambda) {largest_real:.2}");
        // The muscle whose CE length relaxes fastest (largest |d Lce' / d Lce|).
        let (nq, nm) = (model.nq(), model.muscles.len());
        let (rate, i) = (0..nm)
            .map(|i| (j[(2 * nq + nm + i, 2 * nq + nm + i)], i))
            .min_by(|a, b| a.0.total_cmp(&b.0))
            .expect("muscles");
        let mc = &rhs.muscles[i];
        let (act, lce) = (y[2 * nq + i], y[2 * nq + nm + i]);
        let (v, force) = contraction_velocity(mc, muscle_length(mc, &y[..nq]), act, lce);
        println!(
            "  fastest CE: {} d Lce'/d Lce = {rate:.0} 1/s; a = {act:.3}, F = {:.3} Fmax, \
             dLce/dt = {:.2} Vmax, Lce = {:.3} Lopt",
            model.muscles[i].name,
            force / mc.fmax,
            v / mc.vmax,
            lce / mc.lce_opt
        );
        for (label, m, c) in [
            ("friction b_f -> 1e-3", &no_friction, &cfg),
            ("contact damping -> 0", &no_contact_damping, &cfg),
            ("wobbling damping -> 0", &model, &cfg_no_wobble_damping),
            ("no friction, no c. damping", &no_contact, &cfg),
        ] {
            match spectrum(&jacobian(m, c, *tk, y)).first() {
                Some(&l) => println!(
                    "  {label:<26}: largest |lambda| {:9.1} ({})",
                    l.norm(),
                    fmt(l)
                ),
                None => println!("  {label:<26}: QR iteration did not converge"),
            }
        }
    }

    // Explicit DP5 cost at the converged tolerance.
    let mut sim = Simulator::new(&model, &Folded);
    let mut out = Trajectory::default();
    sim.run(&cfg, &hs.q, &hs.u, &mut out).expect("run");
    let reps = 50;
    let start = Instant::now();
    for _ in 0..reps {
        sim.run(&cfg, &hs.q, &hs.u, &mut out).expect("run");
    }
    let per_run = start.elapsed().as_secs_f64() / reps as f64;
    let s = out.stats;
    let mut rhs = Rhs::new(&model, &Folded);
    let (y, mut dy) = (run[30].1.clone(), vec![0.0; run[30].1.len()]);
    let calls = 200_000;
    let start = Instant::now();
    for _ in 0..calls {
        rhs.eval(&cfg, 0.03, std::hint::black_box(&y), &mut dy);
    }
    let per_eval = start.elapsed().as_secs_f64() / calls as f64;
    println!(
        "\nDP5 at rel {:e}, abs {:e}: {} steps, {} rejected, {} rhs calls, {:.2} ms per 200 ms run ({:.0} ns per Rhs::eval, rhs calls alone {:.2} ms); mean step {:.1} us",
        cfg.tolerances.rel,
        cfg.tolerances.abs,
        s.steps,
        s.rejected,
        s.rhs_calls,
        per_run * 1e3,
        per_eval * 1e9,
        per_eval * s.rhs_calls as f64 * 1e3,
        cfg.duration / s.steps as f64 * 1e6
    );
    // What an implicit step would pay besides right-hand sides: a forward-difference
    // Jacobian (n calls) and LU factorisations (real n x n; Radau IIA also a complex one).
    let jac = jacobian(&model, &cfg, 0.03, &y);
    let n = jac.nrows();
    let reps = 2000;
    let start = Instant::now();
    for _ in 0..reps {
        let a = DMatrix::<f64>::identity(n, n) * 1e4 - std::hint::black_box(&jac);
        std::hint::black_box(a.lu());
    }
    let lu_real = start.elapsed().as_secs_f64() / reps as f64;
    let start = Instant::now();
    for _ in 0..reps / 4 {
        let a = DMatrix::from_fn(n, n, |r, c| {
            Complex::new(
                if r == c { 1e4 } else { 0.0 } - jac[(r, c)],
                if r == c { 3e3 } else { 0.0 },
            )
        });
        std::hint::black_box(std::hint::black_box(a).lu());
    }
    let lu_complex = start.elapsed().as_secs_f64() / (reps / 4) as f64;
    println!(
        "implicit overheads: forward-difference Jacobian {n} calls = {:.1} us; LU {n}x{n} real {:.1} us (= {:.0} rhs calls), complex {:.1} us (= {:.0} rhs calls)",
        n as f64 * per_eval * 1e6,
        lu_real * 1e6,
        lu_real / per_eval,
        lu_complex * 1e6,
        lu_complex / per_eval
    );
    println!(
        "steps and rhs calls against the tolerance (stability-limited when they barely move):"
    );
    for rel in [1e-2, 1e-3, 1e-4, SIM_TOLERANCES.0, 1e-6, 1e-8, 1e-9, 1e-10] {
        let mut c = cfg.clone();
        c.tolerances = Tolerances {
            max_steps: 2_000_000,
            ..Tolerances::new(rel, rel * SIM_TOLERANCES.1 / SIM_TOLERANCES.0)
        };
        sim.run(&c, &hs.q, &hs.u, &mut out).expect("run");
        println!(
            "  rel {rel:7.0e}: {:5} steps, {:4} rejected, {:6} rhs calls",
            out.stats.steps, out.stats.rejected, out.stats.rhs_calls
        );
    }
    println!("the same run with one part of the physics switched off:");
    for (label, m, c) in [
        ("as is", &model, &cfg),
        (
            "friction b_f 700 -> 70",
            &{
                let mut m = model.clone();
                m.contacts[0].friction_damping = 70.0;
                m
            },
            &cfg,
        ),
        ("contact damping -> 0", &no_contact_damping, &cfg),
        ("wobbling damping -> 0", &model, &cfg_no_wobble_damping),
    ] {
        let mut sim = Simulator::new(m, &Folded);
        match sim.run(c, &hs.q, &hs.u, &mut out) {
            Ok(()) => println!(
                "  {label:<24}: {:5} steps, {:4} rejected, {:6} rhs calls",
                out.stats.steps, out.stats.rejected, out.stats.rhs_calls
            ),
            Err(e) => println!("  {label:<24}: {e}"),
        }
    }
}
