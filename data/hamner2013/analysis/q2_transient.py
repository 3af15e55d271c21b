"""Q2: what a zero-lag Butterworth at the estimated cutoff (4th order, ~30-35 Hz; range 26-38 Hz) does to a
simulation-like impact transient (1000 N at 30 ms, dip to 600 N at 60 ms, 1900 N at 120 ms), and what
it does to the Fz part of the cost against subject01's measured mean (SD = between-stance SD).
Run: python3 q2_transient.py  (plots/q2_transient.png, q2_results.json)"""
import json
import numpy as np
from scipy.interpolate import PchipInterpolator
import matplotlib; matplotlib.use('Agg'); import matplotlib.pyplot as plt
from common import *

tk = np.array([-0.05, 0, 0.005, 0.015, 0.030, 0.045, 0.060, 0.090, 0.120, 0.160, 0.200, 0.230, 0.25, 0.30])
Fk = np.array([0, 0, 150, 600, 1000, 800, 600, 1300, 1900, 1500, 700, 0, 0, 0])
t = np.arange(-0.05, 0.30 + 1e-9, 1e-3)
sim = np.clip(PchipInterpolator(tk, Fk)(t), 0, None)
i0 = np.argmin(abs(t)); win = slice(i0, i0 + 200)          # the 200 samples of the cost

def feat(y):
    tt = t[win]; yy = y[win]
    a = (tt >= 0.015) & (tt <= 0.045); b = (tt >= 0.045) & (tt <= 0.09)
    pk = yy[a].max(); tpk = tt[a][np.argmax(yy[a])]; dp = yy[b].min(); tdp = tt[b][np.argmin(yy[b])]
    return dict(impact_N=round(float(pk), 0), t_impact_ms=round(1e3 * float(tpk), 0), dip_N=round(float(dp), 0),
                t_dip_ms=round(1e3 * float(tdp), 0), impact_minus_dip_N=round(float(pk - dp), 0),
                F_at_30ms=round(float(y[i0 + 30]), 0), peak_N=round(float(yy.max()), 0))

# measured: subject01 right stances, mean and between-stance SD of Fy over 0-200 ms from the 10 N onset
g, fs = grf('subject01'); tg = g['time']; fy = g['R_vy']
S = np.array([fy[st['i0']:st['i0'] + 200] for st in stances(tg, fy)])
meas, sd = S.mean(0), S.std(0, ddof=1).mean()
out = dict(raw=feat(sim), measured_mean=dict(F_at_30ms=round(float(meas[30]), 0), F_at_60ms=round(float(meas[60]), 0),
           peak=round(float(meas.max()), 0)), SD_Fz_subject01=round(float(sd), 1))
out['J_Fz_raw'] = round(float(np.sum(((sim[win] - meas) / sd) ** 2)), 0)
fig, ax = plt.subplots(1, 2, figsize=(13, 4.6))
ax[0].plot(t * 1e3, sim, 'k', lw=2, label='simulation-like raw')
ax[0].plot(np.arange(200), meas, 'b', lw=2, alpha=.6, label='subject01 R mean (measured)')
cases = [(4, 26), (4, 30), (4, 35), (4, 38), (2, 30), (4, 20), (4, 15), (4, 10), (2, 10)]
for n, fc in cases:
    y = bw_lowpass(sim, fc, 1000, n)
    # also: the same filter applied only to the 0-200 ms window (what a cost routine sees if it
    # filters just the simulated output), with odd padding at both ends
    yw = np.zeros_like(y); yw[win] = bw_lowpass(sim[win], fc, 1000, n)
    k = f'BW{n}_{fc}Hz'
    out[k] = feat(y); out[k]['kept_fraction_of_impact_minus_dip'] = round(out[k]['impact_minus_dip_N'] / out['raw']['impact_minus_dip_N'], 2)
    out[k]['J_Fz'] = round(float(np.sum(((y[win] - meas) / sd) ** 2)), 0)
    out[k]['window_only'] = feat(yw); out[k]['window_only']['J_Fz'] = round(float(np.sum(((yw[win] - meas) / sd) ** 2)), 0)
    out[k]['window_only']['F_at_0ms'] = round(float(yw[i0]), 1)
    if (n, fc) in [(4, 30), (4, 35), (4, 15), (4, 10), (2, 10)]:
        ax[0].plot(t * 1e3, y, label=f'zero-lag BW{n} {fc} Hz')
    if (n, fc) == (4, 30):
        ax[1].plot(t * 1e3, sim, 'k', lw=2, label='raw'); ax[1].plot(t * 1e3, y, label='BW4 30 Hz, filtered with flight padding')
        ax[1].plot(t[win] * 1e3, yw[win], '--', label='BW4 30 Hz, only 0-200 ms filtered (odd padding)')
ax[0].set_xlim(-20, 250); ax[0].set_xlabel('ms from contact'); ax[0].set_ylabel('vertical GRF (N)'); ax[0].legend(fontsize=7); ax[0].grid(alpha=.3)
ax[0].set_title('Impact transient vs zero-lag Butterworth low-pass')
ax[1].set_xlim(-20, 120); ax[1].set_ylim(-100, 2000); ax[1].grid(alpha=.3); ax[1].legend(fontsize=7); ax[1].set_xlabel('ms from contact')
ax[1].set_title('Edge effect: filter with the zeros before contact, not just the window')
fig.tight_layout(); fig.savefig('plots/q2_transient.png', dpi=110); plt.close(fig)
json.dump(out, open('q2_results.json', 'w'), indent=1)
for k, v in out.items(): print(k, v)
