"""Q4: landing speeds at heel strike from the 100 Hz IK: central differences unfiltered vs zero-lag
Butterworth (2nd order run forward+backward, i.e. Winter's '4th-order zero-lag') at 6/8/10/12/15 Hz,
vs one-sided polynomial fits through the pre-contact flight frames.
Heel-strike frame k = first IK frame at/after the 10 N onset (what stance does today).
Run: python3 q4_speeds.py  (q4_results.json, q4_table.txt, plots/q4_*.png)"""
import json
import numpy as np
import matplotlib; matplotlib.use('Agg'); import matplotlib.pyplot as plt
from common import *
FCS = [6, 8, 10, 12, 15]
def vars_for(side):
    s = side.lower()
    return {'knee': f'knee_angle_{s}', 'ankle': f'ankle_angle_{s}', 'hip_flex': f'hip_flexion_{s}', 'pelvis_vy': 'pelvis_ty'}
def cd(q, k, dt=0.01):
    return (q[k + 1] - q[k - 1]) / (2 * dt) if 0 < k < len(q) - 1 else np.nan
def onesided(t, q, t0, idx, deg=2):
    c = np.polyfit(t[idx] - t0, q[idx], deg)
    return c[-2], (2 * c[0] if deg >= 2 else np.nan)   # slope and 2nd derivative at t0
rows = []
for s in SUBJ:
    I = ik(s); t = np.round(I['time'], 4); g, fs = grf(s)
    for side in 'RL':
        st_all = stances(g['time'], g[side + '_vy'])
        for n, st in enumerate(st_all):
            t0 = st['start']; k = int(np.searchsorted(t, t0 - 1e-9))
            if k >= len(t) - 1: continue
            pre = np.where(t < t0 - 1e-9)[0]
            for vn, col in vars_for(side).items():
                q = I[col].copy(); scale = 1.0 if vn == 'pelvis_vy' else 180 / np.pi
                r = dict(subject=s, side=side, n=n + 1, onset=round(float(t0), 3), frame=float(t[k]), var=vn,
                         edge=bool(k == 0 or st['i0'] == 0 or not st['whole']))
                r['cd_raw'] = cd(q, k) * scale
                for fc in FCS:
                    qf = bw_lowpass(q, fc, 100, 2); r[f'cd_bw{fc}'] = cd(qf, k) * scale
                    if fc == 8: r['cd_bw8_order4'] = cd(bw_lowpass(q, fc, 100, 4), k) * scale
                # one-sided fits: (a) quadratic through the last 6 pre-contact frames, slope at t0
                if len(pre) >= 6:
                    idx = pre[-6:]; v, a = onesided(t, q, t0, idx, 2); r['pre6_quad'] = v * scale; r['pre6_quad_acc'] = a * scale
                    v, _ = onesided(t, q, t0, pre[-4:], 1); r['pre4_lin'] = v * scale
                    # (b) quadratic over a window ending at the heel-strike frame (k-5..k)
                    v, _ = onesided(t, q, t0, np.arange(k - 5, k + 1), 2); r['win_k5_quad'] = v * scale
                # timing: the same unfiltered data, but the derivative taken at the 1000 Hz onset t0
                from scipy.interpolate import CubicSpline
                cs = CubicSpline(t, q); r['spline_t0'] = float(cs(t0, 1)) * scale
                r['spline_t0_bw12'] = float(CubicSpline(t, bw_lowpass(q, 12, 100, 2))(t0, 1)) * scale
                r['accel_at_t0'] = float(cs(t0, 2)) * scale
                r['lag_ms'] = 1e3 * (t[k] - t0)
                # post-contact reference: raw CD at k+2 (20 ms in stance)
                r['cd_raw_k+2'] = cd(q, k + 2) * scale
                rows.append(r)
json.dump(rows, open('q4_results.json', 'w'), indent=1, default=float)
keys = ['spline_t0', 'spline_t0_bw12', 'cd_raw'] + [f'cd_bw{fc}' for fc in FCS] + ['cd_bw8_order4', 'pre6_quad', 'pre4_lin', 'win_k5_quad', 'cd_raw_k+2']
with open('q4_table.txt', 'w') as fo:
    hdr = 'subject side n onset  var       ' + ' '.join(f'{k:>10s}' for k in keys) + '  (deg/s; pelvis_vy m/s)'
    fo.write(hdr + '\n'); print(hdr)
    for r in rows:
        line = f"{r['subject']} {r['side']} {r['n']} {r['onset']:.3f} {r['var']:9s} " + ' '.join(f"{r.get(k, np.nan):10.2f}" if r['var'] != 'pelvis_vy' else f"{r.get(k, np.nan):10.3f}" for k in keys) + (' EDGE' if r['edge'] else '')
        fo.write(line + '\n'); print(line)
    # summary: filtered minus raw, per variable over non-edge stances
    fo.write('\nSummary over non-edge stances (mean, min, max of filtered - unfiltered CD; and of raw CD - pre6_quad):\n')
    for vn in ['knee', 'ankle', 'hip_flex', 'pelvis_vy']:
        R = [r for r in rows if r['var'] == vn and not r['edge']]
        for k in [f'cd_bw{fc}' for fc in FCS] + ['cd_bw8_order4', 'pre6_quad', 'win_k5_quad', 'spline_t0', 'spline_t0_bw12']:
            d = np.array([r[k] - r['cd_raw'] for r in R if k in r and np.isfinite(r['cd_raw'])])
            a = np.array([abs(r[k]) - abs(r['cd_raw']) for r in R if k in r and np.isfinite(r['cd_raw'])])
            line = f'{vn:9s} {k:14s} n={len(d):2d}  diff mean {d.mean():8.3f}  min {d.min():8.3f}  max {d.max():8.3f} | |filt|-|raw| mean {a.mean():8.3f}'
            fo.write(line + '\n'); print(line)
        d = np.array([r['pre6_quad'] - r['spline_t0'] for r in R if 'pre6_quad' in r])
        line = f'{vn:9s} pre6_quad - spline_t0  n={len(d)} mean {d.mean():8.3f} min {d.min():8.3f} max {d.max():8.3f}'
        fo.write(line + '\n'); print(line)
        acc0 = np.array([r['accel_at_t0'] for r in R]); lag = np.array([r['lag_ms'] for r in R])
        line = f'{vn:9s} acceleration at onset mean {acc0.mean():.1f} (min {acc0.min():.1f}, max {acc0.max():.1f}); x frame lag (mean {lag.mean():.1f} ms) -> speed error of frame-k CD vs t0: mean {np.mean(acc0*lag/1e3):.3f}, max abs {np.max(abs(acc0*lag/1e3)):.3f}'
        fo.write(line + '\n'); print(line)
        acc = np.array([r['pre6_quad_acc'] for r in R if 'pre6_quad_acc' in r])
        line = f'{vn:9s} pre-contact quadratic 2nd derivative: mean {acc.mean():.2f} (SD {acc.std():.2f})' + (' m/s^2' if vn == 'pelvis_vy' else ' deg/s^2')
        fo.write(line + '\n'); print(line)
# plot: subject01 R stance 2 and subject10 R stance 3 time courses of speed around heel strike
fig, axs = plt.subplots(2, 4, figsize=(17, 7))
for row, (s, nst) in enumerate((('subject01', 2), ('subject10', 3))):
    I = ik(s); t = np.round(I['time'], 4); g, _ = grf(s); st = stances(g['time'], g['R_vy'])[nst - 1]; t0 = st['start']
    for ax, (vn, col) in zip(axs[row], vars_for('R').items()):
        q = I[col]; sc = 1.0 if vn == 'pelvis_vy' else 180 / np.pi
        m = (t > t0 - 0.12) & (t < t0 + 0.1)
        ax.plot((t[m] - t0) * 1e3, np.gradient(q, 0.01)[m] * sc, 'k.-', label='raw CD')
        for fc in FCS:
            ax.plot((t[m] - t0) * 1e3, np.gradient(bw_lowpass(q, fc, 100, 2), 0.01)[m] * sc, lw=1, label=f'BW {fc} Hz')
        pre = np.where(t < t0 - 1e-9)[0][-6:]; c = np.polyfit(t[pre] - t0, q[pre], 2)
        tt = np.linspace(t[pre[0]] - t0, 0.0, 20); ax.plot(tt * 1e3, (2 * c[0] * tt + c[1]) * sc, 'm--', lw=2, label='quadratic, 6 pre-contact frames')
        ax.axvline(0, c='gray'); ax.set_title(f'{s} R{nst}: d/dt {col}'); ax.grid(alpha=.3); ax.set_xlabel('ms from 10 N onset')
    axs[row][0].legend(fontsize=6)
fig.tight_layout(); fig.savefig('plots/q4_speeds_timecourse.png', dpi=100)

# Is the IK already smooth? cubic-prediction residual of each angle (deg) over the whole file
with open('q4_table.txt', 'a') as fo:
    for sj in SUBJ:
        I = ik(sj); line = sj + ' IK cubic-prediction residual RMS: '
        for col in ['knee_angle_r', 'ankle_angle_r', 'hip_flexion_r', 'pelvis_tilt', 'pelvis_list']:
            q = I[col] * 180 / np.pi; rr = q[2:-2] - (-q[:-4] + 4 * q[1:-3] + 4 * q[3:-1] - q[4:]) / 6
            line += f'{col} {np.sqrt(np.mean(rr**2)):.4f} deg; '
        q = I['pelvis_ty'] * 1000; rr = q[2:-2] - (-q[:-4] + 4 * q[1:-3] + 4 * q[3:-1] - q[4:]) / 6
        line += f'pelvis_ty {np.sqrt(np.mean(rr**2)):.4f} mm'
        fo.write(line + '\n'); print(line)
