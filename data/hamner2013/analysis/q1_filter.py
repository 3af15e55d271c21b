"""Q1: was the 1000 Hz GRF low-pass filtered? Evidence: noise floor, stance spectra,
onset/offset exponential tails, re-filtering test, fit of a filtered 'kink' onset model.
Run: python3 q1_filter.py  (writes plots/q1_*.png and q1_results.json)"""
import json
import numpy as np
from scipy.signal import butter, filtfilt, freqz
from scipy.optimize import least_squares
import matplotlib; matplotlib.use('Agg'); import matplotlib.pyplot as plt
from common import *

FULL = ['subject01', 'subject08', 'subject10']
res = {}

# ---------- (a) noise floor: cubic-prediction residual in mid-stance ----------
res['noise'] = {}
for s in FULL:
    g, fs = grf(s)
    for side in 'RL':
        fy = g[side + '_vy']
        r = fy[2:-2] - (-fy[:-4] + 4 * fy[1:-3] + 4 * fy[3:-1] - fy[4:]) / 6
        m = fy[2:-2] > 200
        res['noise'][f'{s}_{side}'] = float(np.sqrt(np.mean(r[m] ** 2)))
# white noise sigma gives residual RMS sigma*sqrt(1+(1+16+16+1)/36)=1.40 sigma
# ---------- (b) per-stance Hann periodogram of Fy and dFy/dt ----------
NFFT = 2048
f = np.fft.rfftfreq(NFFT, 1e-3)
def stance_psd(x):
    w = np.hanning(len(x)); xw = (x - 0 * x.mean()) * w
    X = np.fft.rfft(xw, NFFT)
    return 2 * np.abs(X) ** 2 / (1000 * np.sum(w ** 2))
psd = {}; dpsd = {}; segs = []
for s in FULL:
    g, fs = grf(s); t = g['time']
    for side in 'RL':
        fy = g[side + '_vy']
        for st in stances(t, fy):
            if not st['whole']:
                continue
            x = fy[st['i0']:st['i1']]
            segs.append((s, side, st['start'], x))
            psd.setdefault(s, []).append(stance_psd(x))
            dpsd.setdefault(s, []).append(stance_psd(np.gradient(x, 1e-3)))
fig, ax = plt.subplots(1, 2, figsize=(12, 4.5))
for s in FULL:
    P = np.mean(psd[s], 0); dP = np.mean(dpsd[s], 0)
    ax[0].loglog(f[1:], P[1:], label=f'{s} (n={len(psd[s])})')
    ax[1].loglog(f[1:], dP[1:], label=s)
    # frequency where PSD of Fy falls 60/100/140 dB below its 5 Hz level
    ref = P[np.argmin(abs(f - 5))]
    res.setdefault('psd_drop', {})[s] = {f'{db}dB': float(f[np.argmax((f > 5) & (P < ref * 10 ** (-db / 10)))]) for db in (40, 60, 80, 100)}
    res.setdefault('psd_levels', {})[s] = {f'{fq}Hz': float(P[np.argmin(abs(f - fq))]) for fq in (10, 20, 30, 40, 50, 60, 80, 100, 150, 200, 300)}
# reference: white-noise floor of a raw plate, sigma = 0.3 N (about 1 LSB) -> 2 sigma^2/fs
for a in ax:
    a.axhline(2 * 0.3 ** 2 / 1000, color='k', ls=':', lw=1)
ax[0].text(150, 2 * 0.09 / 1000 * 2, 'white noise 0.3 N RMS', fontsize=8)
ax[0].set_title('Vertical GRF, Hann-windowed stance periodogram (1000 Hz)')
ax[1].set_title('d(Fy)/dt, same')
for a in ax:
    a.set_xlabel('Hz'); a.set_xlim(2, 500); a.grid(True, which='both', alpha=.3); a.legend(fontsize=8)
ax[0].set_ylabel('N$^2$/Hz'); ax[1].set_ylabel('(N/s)$^2$/Hz')
# Butterworth zero-lag responses |H|^2 (filtfilt) for shape reference, scaled to P(10 Hz)
P01 = np.mean(psd['subject01'], 0)
for n, fc, c in ((2, 30, 'r'), (4, 50, 'm')):
    H2 = 1 / (1 + (f / fc) ** (2 * n))  # single pass |H|; filtfilt power = |H|^4
    ax[0].loglog(f[1:], (H2 ** 2)[1:] * P01[np.argmin(abs(f - 20))] * (20 / np.maximum(f[1:], 1)) ** 4, c + '--', lw=.8,
                 label=f'f$^{{-4}}$ x filtfilt BW{n} {fc} Hz (shape only)')
ax[0].legend(fontsize=7)
fig.tight_layout(); fig.savefig('plots/q1_psd.png', dpi=110); plt.close(fig)

# ---------- (c) onset / offset exponential tails ----------
res['tails'] = []
for s, side, t0, x in segs:
    a = x[:15]; b = x[-15:]
    k_on = np.polyfit(np.arange(2, 12), np.log(x[2:12]), 1)[0] * 1000
    k_off = -np.polyfit(np.arange(10), np.log(x[-10:]), 1)[0] * 1000
    res['tails'].append(dict(subject=s, side=side, start=round(float(t0), 3), growth_per_s=round(float(k_on), 1),
                             decay_per_s=round(float(k_off), 1), ms_10_to_50N=int(np.argmax(x > 50)),
                             ms_10_to_200N=int(np.argmax(x > 200)), F_5ms=round(float(x[5]), 1), F_10ms=round(float(x[10]), 1),
                             F_20ms=round(float(x[20]), 1)))

# ---------- (d) re-filtering test ----------
# If x was already zero-lag filtered at fc0, filtfilt(x, fc) for fc > fc0 changes x very little.
fcs = np.array([10, 15, 20, 25, 30, 35, 40, 50, 60, 80, 100, 150, 200])
def refilter_curve(fy, order):
    m = fy > 200
    # ignore 30 ms at each stance edge (the 10 N zeroing step rings there)
    edge = np.convolve((fy > 10).astype(float), np.ones(61) / 61, 'same') > 0.999
    m &= edge
    return np.array([np.sqrt(np.mean((bw_lowpass(fy, fc, 1000, order) - fy)[m] ** 2)) for fc in fcs])
# synthetic raw-like signal for calibration: measured-like stance made of a kinked onset +
# impact transient + white noise 0.3 N, then filtered at known fc0
def synth_raw(seed=0, noise=0.3):
    rng = np.random.default_rng(seed); t = np.arange(-0.2, 0.45, 1e-3); F = np.zeros_like(t)
    for k, tc in enumerate((0.0,)):
        tt = t - tc; T = 0.24
        act = (tt > 0) & (tt < T)
        F[act] += 1900 * np.sin(np.pi * tt[act] / T) ** 1.5
        imp = (tt > 0)
        F[imp] += 900 * (tt[imp] / 0.012) * np.exp(1 - tt[imp] / 0.012) * (tt[imp] < 0.1)
    F = F + rng.normal(0, noise, len(t))
    return t, F
fig, ax = plt.subplots(1, 2, figsize=(12, 4.5))
res['refilter'] = {}
for j, order in enumerate((2, 4)):
    for s in FULL:
        g, _ = grf(s)
        c = np.mean([refilter_curve(g[sd + '_vy'], order) for sd in 'RL'], 0)
        res['refilter'][f'{s}_order{order}'] = dict(zip(map(int, fcs), np.round(c, 4).tolist()))
        ax[j].loglog(fcs, c, 'o-', label=s)
    tS, FS = synth_raw()
    c = refilter_curve(np.where(FS > 10, FS, 0), order)
    ax[j].loglog(fcs, c, 'k-', lw=2, label='synthetic raw (noise 0.3 N)')
    res['refilter'][f'synthraw_order{order}'] = dict(zip(map(int, fcs), np.round(c, 4).tolist()))
    for fc0, ls in ((20, ':'), (30, '--'), (50, '-.')):
        x = bw_lowpass(FS, fc0, 1000, 4); x = np.where(x > 10, x, 0)
        c = refilter_curve(x, order)
        res['refilter'][f'synth_BW4_{fc0}Hz_order{order}'] = dict(zip(map(int, fcs), np.round(c, 4).tolist()))
        ax[j].loglog(fcs, c, 'k' + ls, lw=1, label=f'synthetic filtered BW4 {fc0} Hz')
    ax[j].set_title(f'RMS change when re-filtered (zero-lag BW order {order}), mid-stance')
    ax[j].set_xlabel('re-filter cutoff (Hz)'); ax[j].set_ylabel('RMS change (N)'); ax[j].grid(True, which='both', alpha=.3)
    ax[j].legend(fontsize=7)
fig.tight_layout(); fig.savefig('plots/q1_refilter.png', dpi=110); plt.close(fig)

# ---------- (e) fit a zero-lag-filtered kinked onset to the first 40 ms ----------
# raw model: F = 0 for t < t0, F = u (s + q u + c u^2) for u = t - t0 >= 0 ; filtered with
# filtfilt Butterworth (order n, fc); compare with data for samples >= 10 N (and < 10 N before).
W = 40
def model(p, n, fc, tt):
    t0, sl, q, c = p
    tg = np.arange(-0.15, 0.15, 1e-3)
    u = np.clip(tg - t0, 0, None)
    raw = u * (sl + q * u + c * u ** 2) * 1e3
    # continue beyond the fit window smoothly (hold the trend) to avoid end effects
    y = bw_lowpass(raw, fc, 1000, n)
    return np.interp(tt, tg, y), np.interp(tt, tg, raw)
def fit_onset(x, n, fc):
    tt = np.arange(-15, W) * 1e-3   # threshold sample at t=0
    y = np.concatenate([np.zeros(15), x[:W]])
    wts = np.where(tt >= 0, 1.0, 0.0)
    def r(p):
        m, _ = model(p, n, fc, tt)
        pre = np.where(tt < 0, np.clip(m - 10, 0, None), 0)  # model must stay < 10 N before
        return np.concatenate([(m - y) * wts, pre])
    best = None
    for t0g in (0.0, 0.005, 0.01, 0.015):
        sol = least_squares(r, [t0g, 5, 0, 0], bounds=([-0.02, 0, -1e4, -1e6], [0.03, 200, 1e4, 1e6]))
        if best is None or sol.cost < best.cost:
            best = sol
    return best
import sys
if '--onset-fit' not in sys.argv:   # slow (~5 min) and ill-conditioned; kept for the record
    onset_fc = []
res['onset_fit'] = []
if onset_fc == []:
    pass
else:
    onset_fc = [10, 15, 20, 25, 30, 40, 50, 60, 80, 120]
    res['onset_fit'] = []
    fig, ax = plt.subplots(1, 2, figsize=(12, 4.5))
    for s, side, t0, x in segs:
        row = dict(subject=s, side=side, start=round(float(t0), 3))
        for n in (2, 4):
            rms = []; t0s = []
            for fc in onset_fc:
                sol = fit_onset(x, n, fc)
                rms.append(float(np.sqrt(2 * sol.cost / W))); t0s.append(float(sol.x[0]))
            k = int(np.argmin(rms))
            row[f'order{n}'] = dict(best_fc=onset_fc[k], rms=round(rms[k], 2), rms_by_fc=dict(zip(onset_fc, np.round(rms, 2).tolist())),
                                    kink_after_threshold_ms=round(1000 * t0s[k], 1))
        res['onset_fit'].append(row)
    # plot the subject01 right stance 2 onset with fits
    s, side, t0, x = [q for q in segs if q[0] == 'subject01' and q[1] == 'R'][1]
    tt = np.arange(-15, W) * 1e-3
    for j, n in enumerate((2, 4)):
        ax[j].plot(np.arange(0, W), x[:W], 'ko', ms=3, label=f'measured {s} R @ {t0:.3f} s')
        for fc in (15, 25, 40, 80):
            sol = fit_onset(x, n, fc); m, raw = model(sol.x, n, fc, tt)
            ax[j].plot(tt * 1e3, m, label=f'BW{n} {fc} Hz fit, rms {np.sqrt(2*sol.cost/W):.1f} N')
            if fc == 25 and n == 2 or fc == 40 and n == 4:
                ax[j].plot(tt * 1e3, raw, ':', c='gray', label=f'its raw (kink at {1e3*sol.x[0]:.1f} ms)')
        ax[j].axhline(10, c='k', lw=.5); ax[j].set_xlabel('ms after 10 N threshold'); ax[j].set_ylabel('Fy (N)')
        ax[j].set_title(f'Onset fit: kinked raw force filtered by zero-lag BW order {n}'); ax[j].legend(fontsize=7)
        ax[j].set_ylim(-20, max(x[:W]) * 1.1)
    fig.tight_layout(); fig.savefig('plots/q1_onset_fit.png', dpi=110); plt.close(fig)
    
    
# ---------- (f) overview plot of every stance, first 60 ms on log scale + whole stance ----------
fig, ax = plt.subplots(1, 2, figsize=(12, 4.5))
for s, side, t0, x in segs:
    c = {'subject01': 'C0', 'subject08': 'C1', 'subject10': 'C2'}[s]
    ax[0].semilogy(np.arange(len(x[:60])), x[:60], c=c, lw=.8)
    ax[1].plot(np.arange(len(x)), x, c=c, lw=.8)
tS, FS = synth_raw(); i0 = np.argmax(tS >= 0)
ax[0].semilogy(np.arange(60), np.clip(FS[i0:i0 + 60], 1, None), 'k--', label='raw-like kinked onset (synthetic)')
for a in ax: a.set_xlabel('ms after 10 N threshold'); a.grid(alpha=.3)
ax[0].set_title('Onset, log scale (colours: s01, s08, s10): straight line = exponential tail')
ax[1].set_title('All whole stances (1000 Hz)'); ax[0].legend(fontsize=8); ax[0].set_ylabel('Fy (N)')
fig.tight_layout(); fig.savefig('plots/q1_onsets.png', dpi=110); plt.close(fig)

json.dump(res, open('q1_results.json', 'w'), indent=1)
print(json.dumps({k: res[k] for k in ('noise', 'psd_drop', 'psd_levels', 'refilter')}, indent=1))
for r in res['tails']: print(r)
for r in res['onset_fit']: print(r['subject'], r['side'], r['start'], {n: (r[n]['best_fc'], r[n]['rms'], r[n]['kink_after_threshold_ms']) for n in ('order2', 'order4')})
