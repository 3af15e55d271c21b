# Muscle stimulation and pelvis wobbling-mass parameters for the bundled 45-degree sidestep
# (stance simulate --controls), for model/mclean2003.yaml.
#
# A PLAUSIBLE DEFAULT CHOSEN BY STANCE, NOT MEASURED DATA and not the paper's optimized
# solution (which was not published as numbers): a random search from typical sidestep
# muscle activity, tuned with data/sidestep/heelstrike.yaml until the bundled run is
# physical (see that file). The pattern is one solution among many, with more
# co-contraction than measured EMG shows. Fit them to your subject's data.

# Stimulation nodes after heel strike, in milliseconds (fixed by the simulator; stimulation
# is piecewise linear between them).
node_times_ms: [0, 50, 100, 150, 200]

# Stimulation u(t) of each of the 11 control groups at the node times: 0 = none,
# 1 = maximal. The activation a starts at u(0) (steady state at heel strike).
stimulation:
  iliopsoas:          [0.32, 0.00, 0.47, 0.18, 0.00]
  hip_extensors:      [0.06, 0.84, 0.01, 0.30, 0.16]
  hip_adductors:      [0.29, 1.00, 0.28, 0.64, 0.26]
  hip_abductors:      [0.23, 0.80, 0.61, 0.94, 0.00]
  rectus_femoris:     [0.09, 0.37, 1.00, 0.14, 0.95]
  vasti:              [0.46, 0.45, 0.00, 0.66, 0.66]
  hamstrings:         [0.69, 0.20, 0.27, 0.41, 0.05]
  plantar_flexors:    [0.12, 0.22, 0.23, 0.54, 0.57]
  tibialis_posterior: [0.24, 0.18, 0.37, 0.00, 0.00]
  tibialis_anterior:  [0.80, 0.00, 0.43, 0.00, 0.74]
  peroneals:          [0.76, 0.00, 0.65, 0.69, 0.63]

# Wobbling masses: linear spring stiffness (N/m) and damping (N s/m) along the host
# segment's x, y, z axes. The pelvis mass's six values are fitted parameters in the paper;
# a wobbling mass left out keeps the model file's values.
wobbling:
  pelvis_wobble:
    stiffness_N_per_m: [37800.0, 37800.0, 37800.0]
    damping_N_s_per_m: [164.0, 164.0, 164.0]
