# SYNTHETIC sidestep data set made by stance (not measured). See README.md.
description: SYNTHETIC 45-degree sidestep, right support foot, 10 trials made by stance synth (seed 2003)
synthetic: true
mapping: ../mappings/opensim_right.yaml
trials:
  - {kinematics: trial01_ik.mot, grf: trial01_grf.mot}
  - {kinematics: trial02_ik.mot, grf: trial02_grf.mot}
  - {kinematics: trial03_ik.mot, grf: trial03_grf.mot}
  - {kinematics: trial04_ik.mot, grf: trial04_grf.mot}
  - {kinematics: trial05_ik.mot, grf: trial05_grf.mot}
  - {kinematics: trial06_ik.mot, grf: trial06_grf.mot}
  - {kinematics: trial07_ik.mot, grf: trial07_grf.mot}
  - {kinematics: trial08_ik.mot, grf: trial08_grf.mot}
  - {kinematics: trial09_ik.mot, grf: trial09_grf.mot}
  - {kinematics: trial10_ik.mot, grf: trial10_grf.mot}
