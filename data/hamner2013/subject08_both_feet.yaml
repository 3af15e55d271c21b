# Hamner & Delp (2013) running at 5 m/s, subject08: MEASURED data, both feet pooled (see README.md).
# Each file pair is listed twice: once with the data set's right-foot mapping, once with the
# mirrored left-foot mapping, so that the between-trial SD rests on every stance of the files.
# The full-rate grf.mot (header datarows 5151 is stale: noted, not refused); its first right
# stance starts 7 ms before the first IK frame and is skipped with a note.
description: Hamner & Delp (2013) subject08 running at 5.0 m/s, right and left stances pooled (measured)
synthetic: false
mapping: mapping.yaml
trials:
  - {kinematics: ../../../shared/data/hamner2013_running/subject08/run500_ik.mot, grf: ../../../shared/data/hamner2013_running/subject08/grf.mot}
  - {kinematics: ../../../shared/data/hamner2013_running/subject08/run500_ik.mot, grf: ../../../shared/data/hamner2013_running/subject08/grf.mot, mapping: mapping_left.yaml}
# The IK locked both subtalar joints (constant angles, see the data's README).
lock: [subtalar_inversion]
