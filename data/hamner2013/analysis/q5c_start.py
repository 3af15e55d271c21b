"""Q5 check: subject01 hip_adduction_r and pelvis_list through each right stance (deg), every 20 ms. Run: python3 q5c_start.py"""
import numpy as np
from common import *
I = ik('subject01'); t = np.round(I['time'], 3)
for t0 in (0.55, 1.15, 1.78):
    k = np.searchsorted(t, t0)
    print(t0, 'hip_add', np.round(I['hip_adduction_r'][k:k + 22:2] * 57.2958, 1), '\n      pelvis_list', np.round(I['pelvis_list'][k:k + 22:2] * 57.2958, 1))
print('hip_add_r over the whole file, every 50 ms:', np.round(I['hip_adduction_r'][::5] * 57.2958, 1))
