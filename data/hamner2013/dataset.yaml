# Hamner & Delp (2013) running at 5 m/s, subject01 (AddBiomechanics processing): MEASURED data.
# Files live in the workplace's shared data folder beside this repository (see its README).
description: Hamner & Delp (2013) subject01 running at 5.0 m/s, right stances (measured)
synthetic: false
mapping: mapping.yaml
trials:
  - {kinematics: ../../../shared/data/hamner2013_running/subject01/run500_ik.mot, grf: ../../../shared/data/hamner2013_running/subject01/grf.mot}
