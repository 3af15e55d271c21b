# As opensim_right.yaml, for a LEFT support foot mirrored onto the model's right leg:
# the medio-lateral axis flips (model x = -OpenSim Z), so pelvis list and rotation flip;
# OpenSim's left-leg hip adduction and rotation are already anatomical (positive =
# adduction, internal), so they keep their sign.
name: opensim_left
foot: left
coordinates:
  pelvis_tx: {column: pelvis_tz, sign: -1}
  pelvis_ty: {column: pelvis_tx, sign: 1}
  pelvis_tz: {column: pelvis_ty, sign: 1}
  pelvis_somersault: {column: pelvis_tilt, sign: 1}
  pelvis_tilt: {column: pelvis_list, sign: -1}
  pelvis_twist: {column: pelvis_rotation, sign: -1}
  hip_flexion: {column: hip_flexion_l, sign: 1}
  hip_adduction: {column: hip_adduction_l, sign: 1}
  hip_internal_rotation: {column: hip_rotation_l, sign: 1}
  knee_extension: {column: knee_angle_l, sign: 1}
  ankle_dorsiflexion: {column: ankle_angle_l, sign: 1}
  subtalar_inversion: {column: subtalar_angle_l, sign: 1}
grf:
  x: {column: L_ground_force_vz, sign: -1}
  y: {column: L_ground_force_vx, sign: 1}
  z: {column: L_ground_force_vy, sign: 1}
