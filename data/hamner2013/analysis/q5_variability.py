"""Q5: per-subject between-stance variability over the 200 ms after the 10 N onset, and the
chi-square confidence interval of an SD from n stances.  A stance counts if it is whole in the GRF
(zeros on both sides) and the IK covers [onset, onset+200 ms].  Signals are put on a 1 ms grid from
the onset (GRF: 1000 Hz samples; IK: cubic spline of the 100 Hz frames); SD per sample (ddof=1),
then averaged over the 200 samples (as the spec's SD_j).
Run: python3 q5_variability.py  (q5_results.json, q5_table.txt, plots/q5_stances.png)"""
import json
import numpy as np
from scipy.interpolate import CubicSpline
from scipy.stats import chi2
import matplotlib; matplotlib.use('Agg'); import matplotlib.pyplot as plt
from common import *
tt = np.arange(200) * 1e-3
out = {}; lines = []
fig, axs = plt.subplots(4, 6, figsize=(20, 11))
for si, s in enumerate(SUBJ):
    I = ik(s); ti = I['time']; g, fs = grf(s); tg = g['time']
    for side in 'RL':
        sl = side.lower()
        V = {'Fy_N': None, 'pelvis_tilt(OpenSim sagittal)_deg': 'pelvis_tilt', 'pelvis_list(model tilt)_deg': 'pelvis_list',
             f'hip_adduction_{sl}_deg': f'hip_adduction_{sl}', f'knee_angle_{sl}_deg': f'knee_angle_{sl}', f'ankle_angle_{sl}_deg': f'ankle_angle_{sl}'}
        all_st = stances(tg, g[side + '_vy'])
        ok = [st for st in all_st if st['whole'] and st['start'] >= ti[0] - 1e-9 and st['start'] + 0.2 <= ti[-1] + 1e-9]
        rec = dict(n_detected=len(all_st), n_used=len(ok), starts=[round(float(st['start']), 3) for st in ok],
                   excluded=[round(float(st['start']), 3) for st in all_st if st not in ok], sd={}, mean_range={})
        for j, (vn, col) in enumerate(V.items()):
            M = []
            for st in ok:
                t0 = st['start']
                if col is None:
                    M.append(np.interp(t0 + tt, tg, g[side + '_vy']))
                else:
                    M.append(CubicSpline(ti, I[col])(t0 + tt) * 180 / np.pi)
            M = np.array(M)
            if len(M) >= 2:
                rec['sd'][vn] = round(float(M.std(0, ddof=1).mean()), 2)
            if side == 'R':
                ax = axs[si, j]
                for m in M: ax.plot(tt * 1e3, m, lw=1)
                ax.set_title(f'{s} R {vn} (n={len(M)})', fontsize=8); ax.grid(alpha=.3)
        out[f'{s}_{side}'] = rec
fig.tight_layout(); fig.savefig('plots/q5_stances.png', dpi=90); plt.close(fig)
# subject04 note: 100 Hz GRF, onset only to the 10 ms grid -> Fy interpolated linearly between frames
ci = {}
for n in range(2, 7):
    df = n - 1
    ci[n] = dict(lo=round(float(np.sqrt(df / chi2.ppf(0.975, df))), 3), hi=round(float(np.sqrt(df / chi2.ppf(0.025, df))), 3))
out['chi2_95CI_of_SD_as_multiple_of_sample_SD'] = ci
# weight in the cost is 1/SD^2 -> its 95% range is [1/hi^2, 1/lo^2]
out['cost_weight_95CI_multiple'] = {n: dict(lo=round(1 / c['hi'] ** 2, 3), hi=round(1 / c['lo'] ** 2, 2)) for n, c in ci.items()}
json.dump(out, open('q5_results.json', 'w'), indent=1)
with open('q5_table.txt', 'w') as fo:
    for k, v in out.items():
        fo.write(f'{k}: {v}\n'); print(k, v)
