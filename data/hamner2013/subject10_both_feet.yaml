# Hamner & Delp (2013) running at 5 m/s, subject10: MEASURED data, both feet pooled (see README.md).
# Each file pair is listed twice: once with the data set's right-foot mapping, once with the
# mirrored left-foot mapping, so that the between-trial SD rests on every stance of the files.
# The full-rate grf.mot (stale datarows 5431); its first right stance starts 1 ms before the
# first IK frame (skipped); a 10-sample blip just over 10 N is noted, not a stance.
description: Hamner & Delp (2013) subject10 running at 5.0 m/s, right and left stances pooled (measured)
synthetic: false
mapping: mapping.yaml
trials:
  - {kinematics: ../../../shared/data/hamner2013_running/subject10/run500_ik.mot, grf: ../../../shared/data/hamner2013_running/subject10/grf.mot}
  - {kinematics: ../../../shared/data/hamner2013_running/subject10/run500_ik.mot, grf: ../../../shared/data/hamner2013_running/subject10/grf.mot, mapping: mapping_left.yaml}
# The IK locked both subtalar joints (constant angles, see the data's README).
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
