"""Q1 (cutoff estimate): filter synthetic raw-like stances (kinked onsets, 3 shapes) with zero-lag
Butterworth order 2/4 at 10-80 Hz, zero them below 10 N like the source, and measure the same onset
statistics as in the data: exponential growth rate just after the 10 N threshold, rise time 10->50 N
and 10->200 N, end-of-stance decay rate; plus the lead of the 10 N crossing over the true contact.
Also a pre-whitened (2nd-difference) spectrum of the data's mid-stance, to see the slope change.
Run: python3 q1b_calibrate.py  (writes q1b_results.json, plots/q1_calibration.png, plots/q1_psd_prewhitened.png)"""
import json
import numpy as np
from scipy.signal import butter, filtfilt
import matplotlib; matplotlib.use('Agg'); import matplotlib.pyplot as plt
from common import *

def raw_shape(kind, t):
    T = 0.24; u = t; F = np.zeros_like(t); a = (u > 0) & (u < T)
    if kind == 'sin':            # linear onset, ~25 N/ms, linear toe-off
        F[a] = 1900 * np.sin(np.pi * u[a] / T)
    elif kind == 'sin15':        # soft u^1.5 onset (no impact)
        F[a] = 1900 * np.sin(np.pi * u[a] / T) ** 1.5
    elif kind == 'impact':       # heel strike: 900 N impact at 12 ms on a sin^1.5 active peak
        F[a] = 1900 * np.sin(np.pi * u[a] / T) ** 1.5
        b = (u > 0)
        F[b] += 900 * (u[b] / 0.012) * np.exp(1 - u[b] / 0.012)
    return F

def stats(x, t):
    st = max(stances(t, x, 10.0, 0.05), key=lambda q: q['i1'] - q['i0'])  # longest run > 10 N
    on, off = st['i0'], st['i1']
    seg = x[on:off]
    g = np.polyfit(np.arange(2, 12), np.log(seg[2:12]), 1)[0] * 1000
    d = -np.polyfit(np.arange(10), np.log(seg[-10:]), 1)[0] * 1000
    return dict(growth=g, decay=d, r50=int(np.argmax(seg > 50)), r200=int(np.argmax(seg > 200)),
                lead_ms=-1000 * t[on], F10=float(seg[10]))

t = np.arange(-0.3, 0.55, 1e-3)
fcs = [10, 12, 15, 20, 25, 30, 35, 40, 50, 60, 80]
out = {}
for kind in ('sin', 'sin15', 'impact'):
    raw = raw_shape(kind, t)
    out[f'{kind}_raw'] = stats(np.where(raw > 10, raw, 0), t)
    for n in (2, 4):
        for fc in fcs:
            y = bw_lowpass(raw, fc, 1000, n); y = np.where(y > 10, y, 0)
            out[f'{kind}_BW{n}_{fc}'] = stats(y, t)

# data statistics (whole stances, 1000 Hz)
dat = []
for s in ['subject01', 'subject08', 'subject10']:
    g, fs = grf(s); tt = g['time']
    for side in 'RL':
        fy = g[side + '_vy']
        for st in stances(tt, fy):
            if st['whole']:
                x = fy[st['i0'] - 1:st['i1'] + 1]
                d = stats(x, tt[st['i0'] - 1:st['i1'] + 1]); d.update(subject=s, side=side, start=round(float(st['start']), 3))
                dat.append(d)
json.dump(dict(synthetic=out, data=dat), open('q1b_results.json', 'w'), indent=1)

fig, ax = plt.subplots(1, 3, figsize=(15, 4.5))
for j, key in enumerate(('growth', 'r200', 'decay')):
    for kind, c in (('sin', 'C0'), ('sin15', 'C1'), ('impact', 'C3')):
        for n, ls in ((2, '-'), (4, '--')):
            ax[j].plot(fcs, [out[f'{kind}_BW{n}_{fc}'][key] for fc in fcs], c=c, ls=ls, label=f'{kind} raw, BW{n}')
    for s, c in (('subject01', 'k'), ('subject08', 'gray'), ('subject10', 'y')):
        v = [d[key] for d in dat if d['subject'] == s]
        ax[j].axhspan(min(v), max(v), color=c, alpha=.25, label=f'{s} data range')
    ax[j].set_xlabel('zero-lag Butterworth cutoff (Hz)'); ax[j].grid(alpha=.3)
ax[0].set_ylabel('growth rate of Fy just after 10 N (1/s)'); ax[0].set_title('onset exponential growth')
ax[1].set_ylabel('ms from 10 N to 200 N'); ax[1].set_title('onset rise time'); ax[1].set_yscale('log')
ax[2].set_ylabel('decay rate of last 10 ms (1/s)'); ax[2].set_title('toe-off exponential tail')
ax[0].legend(fontsize=7)
fig.tight_layout(); fig.savefig('plots/q1_calibration.png', dpi=110); plt.close(fig)

# pre-whitened spectrum: 2nd difference of the interior (Fy > 300 N) of each stance,
# Blackman-Harris window, divided by |2 sin(pi f/fs)|^4 -> PSD of Fy
from scipy.signal.windows import blackmanharris
NF = 2048; f = np.fft.rfftfreq(NF, 1e-3); gain = (2 * np.sin(np.pi * f / 1000)) ** 4
fig, ax = plt.subplots(1, 2, figsize=(12, 4.5)); slopes = {}
for s in ['subject01', 'subject08', 'subject10']:
    g, fs = grf(s); P = []
    for side in 'RL':
        fy = g[side + '_vy']
        idx = np.where(fy > 300)[0]; br = np.where(np.diff(idx) > 1)[0]
        for seg in np.split(idx, br + 1):
            x = np.diff(fy[seg], 2); w = blackmanharris(len(x))
            X = np.fft.rfft(x * w, NF); P.append(2 * np.abs(X) ** 2 / (1000 * np.sum(w ** 2)))
    P = np.mean(P, 0); Pf = P / np.maximum(gain, 1e-30)
    ax[0].loglog(f[2:], P[2:], label=s); ax[1].loglog(f[2:], Pf[2:], label=s)
    # local slope in dB/decade over 1/3-octave-ish bands
    sl = {}
    for lo, hi in ((10, 20), (20, 30), (30, 40), (40, 50), (50, 60), (60, 80), (80, 120)):
        m = (f >= lo) & (f <= hi)
        sl[f'{lo}-{hi}Hz'] = round(float(np.polyfit(np.log10(f[m]), 10 * np.log10(Pf[m]), 1)[0]), 0)
    slopes[s] = sl
for fc, n, c in ((20, 4, 'r'), (40, 2, 'm')):
    ax[1].loglog(f[2:], 1e3 * (1 / (1 + (f[2:] / fc) ** (2 * n))) ** 2 * (10 / f[2:]) ** 4, c + ':', label=f'f^-4 x filtfilt BW{n} {fc} Hz (shape)')
ax[0].axhline(2 * (0.3 ** 2) * 6 / 1000, c='k', ls=':', lw=1); ax[0].text(100, 2e-3, '0.3 N white noise (2nd diff)', fontsize=8)
ax[0].set_title('PSD of 2nd difference of Fy, mid-stance (Fy>300 N)'); ax[1].set_title('same, divided by difference gain = PSD of Fy')
for a in ax: a.grid(True, which='both', alpha=.3); a.set_xlabel('Hz'); a.legend(fontsize=7); a.set_xlim(5, 500)
fig.tight_layout(); fig.savefig('plots/q1_psd_prewhitened.png', dpi=110); plt.close(fig)
json.dump(dict(synthetic=out, data=dat, slopes_dB_per_decade=slopes), open('q1b_results.json', 'w'), indent=1)
print('slopes', json.dumps(slopes, indent=0))
print('data:'); [print({k: (round(v, 1) if isinstance(v, float) else v) for k, v in d.items()}) for d in dat]
print('synthetic:')
for k, v in out.items(): print(k, {a: round(b, 1) for a, b in v.items()})
