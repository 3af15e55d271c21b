# Hamner & Delp (2013) running at 5 m/s, subject01: MEASURED data, both feet pooled (see README.md).
# Each file pair is listed twice: once with the data set's right-foot mapping, once with the
# mirrored left-foot mapping, so that the between-trial SD rests on every stance of the files.
description: Hamner & Delp (2013) subject01 running at 5.0 m/s, right and left stances pooled (measured)
synthetic: false
mapping: mapping.yaml
trials:
  - {kinematics: ../../../shared/data/hamner2013_running/subject01/run500_ik.mot, grf: ../../../shared/data/hamner2013_running/subject01/grf.mot}
  - {kinematics: ../../../shared/data/hamner2013_running/subject01/run500_ik.mot, grf: ../../../shared/data/hamner2013_running/subject01/grf.mot, mapping: mapping_left.yaml}
# The IK locked both subtalar joints (constant angles, see the data's README).
lock: [subtalar_inversion]
