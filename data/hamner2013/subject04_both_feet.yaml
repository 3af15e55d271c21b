# Hamner & Delp (2013) running at 5 m/s, subject04: MEASURED data, both feet pooled (see README.md).
# Each file pair is listed twice: once with the data set's right-foot mapping, once with the
# mirrored left-foot mapping, so that the between-trial SD rests on every stance of the files.
# subject04 has only the 100 Hz Processed GRF (columns ground_force_calcn_r/l_*); onsets are
# known to 10 ms. Its first right stance is under way at the first frame and is skipped.
description: Hamner & Delp (2013) subject04 running at 5.0 m/s, right and left stances pooled, 100 Hz GRF (measured)
synthetic: false
mapping: mapping_calcn.yaml
trials:
  - {kinematics: ../../../shared/data/hamner2013_running/subject04/run500_ik.mot, grf: ../../../shared/data/hamner2013_running/subject04/run500_grf.mot}
  - {kinematics: ../../../shared/data/hamner2013_running/subject04/run500_ik.mot, grf: ../../../shared/data/hamner2013_running/subject04/run500_grf.mot, mapping: mapping_calcn_left.yaml}
# The IK locked both subtalar joints (constant angles, see the data's README).
lock: [subtalar_inversion]
# subject04's 100 Hz force is presumably, as subject01's is (checked in the data's README),
# the full-rate force sampled every 10 ms, so it went through the same low-pass
# (analysis/REPORT.md section 1: a zero-lag Butterworth of about 4th order per pass, -6 dB at
# 30-35 Hz): the simulated GRF goes through it too. `order` is the whole forward-backward filter's (REPORT.md's "BW4" is order 8 here,
# its -6 dB fc of 32-35 Hz is -3 dB at 29-31 Hz). Not modelled: the 1 ms target is linear
# interpolation between the 10 ms samples, which smooths further (about -2.6 dB at 30 Hz) and
# misses up to about 25 N between them (RMS 5-8 N, subject01's 1 kHz stances resampled so);
# heel strikes are known only to 10 ms.
grf_filter: {order: 8, cutoff_hz: 30}
# Heel-strike speeds: the cubic spline's derivative at the heel-strike time (here a 100 Hz
# GRF sample, so on an IK frame), not central differences (REPORT.md section 4).
heel_strike_speeds: spline
