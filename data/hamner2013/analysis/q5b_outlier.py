"""Q5 check: per-stance 0-200 ms means of subject01 right stances (is stance 1, at the IK file start, an outlier?)
Run: python3 q5b_outlier.py"""
import numpy as np
from scipy.interpolate import CubicSpline
from common import *
I = ik('subject01'); ti = I['time']; g, _ = grf('subject01'); tt = np.arange(200) * 1e-3
sts = stances(g['time'], g['R_vy'])
for col in ['pelvis_list', 'pelvis_tilt', 'hip_adduction_r', 'knee_angle_r', 'ankle_angle_r']:
    M = np.array([CubicSpline(ti, I[col])(st['start'] + tt) * 180 / np.pi for st in sts])
    print(f'{col:16s} stance means (deg):', np.round(M.mean(1), 2), ' SD all 3: %.2f  SD stances 2-3: %.2f' % (M.std(0, ddof=1).mean(), M[1:].std(0, ddof=1).mean()))
M = np.array([np.interp(st['start'] + tt, g['time'], g['R_vy']) for st in sts])
print('Fy stance means (N):', np.round(M.mean(1), 1), ' SD all: %.1f, stances 2-3: %.1f' % (M.std(0, ddof=1).mean(), M[1:].std(0, ddof=1).mean()))
