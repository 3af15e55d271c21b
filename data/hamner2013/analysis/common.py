"""Shared loaders for the Hamner & Delp (2013) run500 files (read-only)."""
import numpy as np
from scipy.signal import butter, filtfilt

import os
D = os.environ.get('HAMNER_DATA', os.path.join(os.path.dirname(os.path.abspath(__file__)), '../../../../shared/data/hamner2013_running'))
SUBJ = ['subject01', 'subject04', 'subject08', 'subject10']
MASS = {'subject01': 72.84, 'subject04': 80.47, 'subject08': 82.37, 'subject10': 69.26}

def read_mot(path):
    with open(path) as f:
        lines = f.read().split('\n')
    i = next(k for k, l in enumerate(lines) if l.strip() == 'endheader')
    cols = lines[i + 1].split('\t')
    data = np.array([[float(x) for x in l.split('\t')] for l in lines[i + 2:] if l.strip()])
    return {c: data[:, j] for j, c in enumerate(cols)}

def ik(s):
    return read_mot(f'{D}/{s}/run500_ik.mot')

def grf(s):
    """Return (dict, rate, prefix) with keys normalised to R_vx.. / L_vx.."""
    import os
    p = f'{D}/{s}/grf.mot'
    if os.path.exists(p):
        g = read_mot(p); out = {'time': g['time']}
        for side in 'RL':
            for c in ['vx', 'vy', 'vz', 'px', 'pz']:
                out[f'{side}_{c}'] = g[f'{side}_ground_force_{c}']
        return out, 1000
    g = read_mot(f'{D}/{s}/run500_grf.mot'); out = {'time': g['time']}
    for side, nm in (('R', 'calcn_r'), ('L', 'calcn_l')):
        for c in ['vx', 'vy', 'vz', 'px', 'pz']:
            out[f'{side}_{c}'] = g[f'ground_force_{nm}_{c}']
    return out, 100

def stances(t, fy, thr=10.0, min_dur=0.15):
    """(start, end, i0, i1, whole) : start = first sample > thr, end = first later sample < thr.
    whole = preceded by a sub-threshold sample and followed by one inside the file."""
    above = fy > thr
    out = []
    i = 0; n = len(fy)
    while i < n:
        if above[i]:
            j = i
            while j < n and above[j]:
                j += 1
            dur = (t[j] if j < n else t[-1]) - t[i]
            if dur >= min_dur:
                out.append(dict(start=t[i], end=t[j] if j < n else np.nan, i0=i, i1=j,
                                whole=(i > 0 and j < n)))
            i = j
        else:
            i += 1
    return out

def bw_lowpass(x, fc, fs, order=4):
    b, a = butter(order, fc / (fs / 2))
    return filtfilt(b, a, x, padtype='odd', padlen=min(3 * max(len(a), len(b)), len(x) - 1))
