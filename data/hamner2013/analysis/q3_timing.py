"""Q3: 10 N onset time (1000 Hz GRF; 100 Hz for subject04) vs IK frame times.
Run: python3 q3_timing.py  (q3_results.json, plots/q3_timing.png)"""
import json
import numpy as np
import matplotlib; matplotlib.use('Agg'); import matplotlib.pyplot as plt
from common import *
rows = []
for s in SUBJ:
    g, fs = grf(s); tg = g['time']; ti = np.round(ik(s)['time'], 4)
    for side in 'RL':
        fy = g[side + '_vy']
        for k, st in enumerate(stances(tg, fy)):
            t0 = st['start']
            after = ti[ti >= t0 - 1e-9]; before = ti[ti < t0 - 1e-9]
            fa = after[0] if len(after) else np.nan
            r = dict(subject=s, side=side, n=k + 1, grf_rate=fs, onset=round(float(t0), 3), end=round(float(st['end']), 3),
                     onset_known=bool(st['whole']) or st['i0'] > 0,
                     first_IK_frame_at_or_after=round(float(fa), 3), late_ms=round(1e3 * float(fa - t0), 1),
                     last_IK_frame_before=(round(float(before[-1]), 3) if len(before) else None),
                     early_ms=(round(1e3 * float(t0 - before[-1]), 1) if len(before) else None),
                     starts_before_first_IK_frame=bool(t0 < ti[0] - 1e-9) or (st['i0'] == 0),
                     Fy_at_first_frame_after=round(float(np.interp(fa, tg, fy)), 1),
                     ik_covers_200ms=bool(t0 >= ti[0] - 1e-9 and t0 + 0.2 <= ti[-1] + 1e-9))
            rows.append(r)
json.dump(rows, open('q3_results.json', 'w'), indent=1)
print('subject side n  onset   firstIK>=  late_ms  Fy@frame  before_first_IK  IK covers 0-200ms')
for r in rows:
    print(f"{r['subject']} {r['side']} {r['n']} {r['onset']:.3f} {r['first_IK_frame_at_or_after']:.3f} {r['late_ms']:5.1f} {r['Fy_at_first_frame_after']:7.1f}  {r['starts_before_first_IK_frame']}  {r['ik_covers_200ms']}")
L = [r['late_ms'] for r in rows if r['grf_rate'] == 1000 and not r['starts_before_first_IK_frame']]
print('1000 Hz stances with onset inside IK: n=%d, late ms mean %.1f, min %.0f, max %.0f' % (len(L), np.mean(L), min(L), max(L)))
fig, ax = plt.subplots(figsize=(8, 3.5))
for j, s in enumerate(SUBJ):
    for r in rows:
        if r['subject'] == s:
            ax.plot(r['late_ms'], j + (0.15 if r['side'] == 'R' else -0.15), 'o' if r['side'] == 'R' else 's', c='C0' if r['side'] == 'R' else 'C3',
                    mfc='none' if r['starts_before_first_IK_frame'] else None)
ax.set_yticks(range(4)); ax.set_yticklabels(SUBJ); ax.set_xlabel('first IK frame at/after 10 N onset minus onset (ms); open = onset before first IK frame')
ax.grid(alpha=.3); ax.set_title('How late the heel-strike IK frame is (R circles, L squares)')
fig.tight_layout(); fig.savefig('plots/q3_timing.png', dpi=110)
