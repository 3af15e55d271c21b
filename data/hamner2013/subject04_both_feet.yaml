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
