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
