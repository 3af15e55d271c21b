# Hamner & Delp (2013) running at 5 m/s, subject01 (AddBiomechanics processing): MEASURED data.
# Files live in the workplace's shared data folder beside this repository (see its README).
description: Hamner & Delp (2013) subject01 running at 5.0 m/s, right stances (measured)
synthetic: false
mapping: mapping.yaml
trials:
  - {kinematics: ../../../shared/data/hamner2013_running/subject01/run500_ik.mot, grf: ../../../shared/data/hamner2013_running/subject01/grf.mot}
# The IK of this data set locked the subtalar joint (constant 0.0519 rad, see the data's
# README): the simulations hold it there too, instead of letting it roll free.
lock: [subtalar_inversion]
# The 1000 Hz grf.mot was low-pass filtered before we got it (analysis/REPORT.md section 1:
# no noise floor; a zero-lag Butterworth of about 4th order per pass, -6 dB at 30-35 Hz): the
# simulated GRF goes through the same filter before it is compared. `order` is the whole
# forward-backward filter's (Winter's convention): REPORT.md's "BW4" (scipy butter(4) run by
# filtfilt) is order 8 here, and its -6 dB fc of 32-35 Hz is -3 dB at 29-31 Hz. It changes
# the cost little (REPORT.md section 2).
grf_filter: {order: 8, cutoff_hz: 30}
# Heel-strike speeds: the cubic spline's derivative at the exact 1 kHz heel-strike time, not
# central differences over the IK's 10 ms step, which average the fast deceleration just after
# contact (REPORT.md section 4).
heel_strike_speeds: spline
