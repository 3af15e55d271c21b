from common import *
from scipy.signal import periodogram
# cubic prediction residual from 4 neighbours: x[i] vs (-x[i-2]+4x[i-1]+4x[i+1]-x[i+2])/6
for s in ['subject01','subject08','subject10']:
    g,fs=grf(s); t=g['time']
    for side in 'RL':
        fy=g[side+'_vy']
        r=fy[2:-2]-(-fy[:-4]+4*fy[1:-3]+4*fy[3:-1]-fy[4:])/6
        m=(fy[2:-2]>200)
        d4=np.diff(fy,4)[m[:len(np.diff(fy,4))]]
        print(s,side,'cubic-pred resid RMS (Fy>200N) %.4f N, max %.3f; 4th diff RMS %.4f'%(np.sqrt(np.mean(r[m]**2)),np.abs(r[m]).max(),np.sqrt(np.mean(d4**2))))
