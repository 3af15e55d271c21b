"""Q1: parametric fit of the mid-stance Fy spectrum (pre-whitened, from q1b) to
   PSD(f) = A f^-alpha |H(f)|^4,  |H|^2 = 1/(1+(f/fc)^(2n))  (zero-lag Butterworth, order n)
over 8-95 Hz (above 95 Hz only the 1e-6 N print-rounding floor remains).
Also reports the rounding floor as an equivalent white-noise sigma.  Run: python3 q1c_specfit.py"""
import json
import numpy as np
from scipy.optimize import least_squares
from scipy.signal.windows import blackmanharris
import matplotlib; matplotlib.use('Agg'); import matplotlib.pyplot as plt
from common import *
NF = 2048; f = np.fft.rfftfreq(NF, 1e-3); gain = (2 * np.sin(np.pi * f / 1000)) ** 4
out = {}
fig, axs = plt.subplots(1, 3, figsize=(15, 4.3))
for ax, s in zip(axs, ['subject01', 'subject08', 'subject10']):
    g, fs = grf(s); P = []
    for side in 'RL':
        fy = g[side + '_vy']; idx = np.where(fy > 300)[0]; br = np.where(np.diff(idx) > 1)[0]
        for seg in np.split(idx, br + 1):
            x = np.diff(fy[seg], 2); w = blackmanharris(len(x))
            P.append(2 * np.abs(np.fft.rfft(x * w, NF)) ** 2 / (1000 * np.sum(w ** 2)))
    P = np.mean(P, 0); Pf = P / np.maximum(gain, 1e-30)
    floor = np.median(P[(f > 150) & (f < 300)]) / np.median(gain[(f > 150) & (f < 300)])
    m = (f >= 8) & (f <= 95); lf = np.log10(f[m]); y = np.log10(Pf[m])
    res = {'floor_sigma_N': float(np.sqrt(floor * 500))}
    ax.loglog(f[2:], Pf[2:], 'k', lw=1.5, label=f'{s} data')
    for n in (2, 3, 4, 5, 6):
        def r(p):
            la, al, lfc = p
            return la - al * lf - 2 * np.log10(1 + (f[m] / 10 ** lfc) ** (2 * n)) - y
        best = min((least_squares(r, [y[0] + 2 * lf[0], 2, np.log10(c)]) for c in (15, 25, 40, 60)), key=lambda q: q.cost)
        la, al, lfc = best.x
        res[f'order{n}'] = dict(fc=round(10 ** lfc, 1), alpha=round(al, 2), rms_log10=round(float(np.sqrt(np.mean(best.fun ** 2))), 3))
        ax.loglog(f[m], 10 ** (la - al * lf - 2 * np.log10(1 + (f[m] / 10 ** lfc) ** (2 * n))), '--', lw=1,
                  label=f'BW{n} zero-lag fc={10**lfc:.0f} Hz, f^-{al:.1f}, rms {res[f"order{n}"]["rms_log10"]:.2f} dec')
    out[s] = res
    ax.set_xlim(5, 300); ax.set_xlabel('Hz'); ax.set_ylabel('N$^2$/Hz'); ax.grid(True, which='both', alpha=.3); ax.legend(fontsize=6.5)
    ax.set_title(f'{s}: mid-stance Fy PSD, fits A f^-a |H|^4')
fig.tight_layout(); fig.savefig('plots/q1_specfit.png', dpi=110); plt.close(fig)
json.dump(out, open('q1c_results.json', 'w'), indent=1); print(json.dumps(out, indent=1))

# ---- non-parametric knee: extrapolate the 8-22 Hz power law, find the -6/-20/-40 dB points ----
# zero-lag BW order n: |H|^4 = 1/(1+(f/fc)^(2n))^2 -> -6 dB at fc; -20 dB at fc*(sqrt(10)-1)^(1/2n); -40 dB at fc*99^(1/2n)
print('\nknee analysis (departure from the 8-22 Hz power law):')
knee = {}
for s in ['subject01', 'subject08', 'subject10']:
    g, fs = grf(s); P = []
    for side in 'RL':
        fy = g[side + '_vy']; idx = np.where(fy > 300)[0]; br = np.where(np.diff(idx) > 1)[0]
        for seg in np.split(idx, br + 1):
            x = np.diff(fy[seg], 2); w = blackmanharris(len(x))
            P.append(2 * np.abs(np.fft.rfft(x * w, NF)) ** 2 / (1000 * np.sum(w ** 2)))
    Pf = np.mean(P, 0) / np.maximum(gain, 1e-30)
    m = (f >= 8) & (f <= 22); c = np.polyfit(np.log10(f[m]), np.log10(Pf[m]), 1)
    ratio = np.log10(Pf) - np.polyval(c, np.log10(np.maximum(f, 1)))
    pts = {}
    for db in (6, 20, 40, 60):
        k = np.where((f > 22) & (ratio < -db / 10))[0][0]; pts[db] = float(f[k])
    nest = {db: round(float(np.log((10 ** (db / 20) - 1)) / (2 * np.log(pts[db] / pts[6]))), 1) for db in (20, 40, 60)}
    knee[s] = dict(lowband_slope_dB_per_dec=round(10 * c[0], 0), f_minus6dB=pts[6], f_minus20dB=pts[20], f_minus40dB=pts[40],
                   f_minus60dB=pts[60], implied_order_from_20_40_60dB=nest)
    print(s, knee[s])
out['knee'] = knee
json.dump(out, open('q1c_results.json', 'w'), indent=1)
