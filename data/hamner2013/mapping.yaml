# OpenSim right-foot mapping for the Hamner & Delp (2013) treadmill run at 5 m/s: the belt
# speed is added to the forward pelvis speed so that the model runs over fixed ground.
name: opensim_right_treadmill_5ms
foot: right
coordinates:            # model coordinate: {column, sign}; angles follow the file's inDegrees
  pelvis_tx: {column: pelvis_tz, sign: 1}
  pelvis_ty: {column: pelvis_tx, sign: 1}
  pelvis_tz: {column: pelvis_ty, sign: 1}
  pelvis_somersault: {column: pelvis_tilt, sign: 1}
  pelvis_tilt: {column: pelvis_list, sign: 1}
  pelvis_twist: {column: pelvis_rotation, sign: 1}
  hip_flexion: {column: hip_flexion_r, sign: 1}
  hip_adduction: {column: hip_adduction_r, sign: 1}
  hip_internal_rotation: {column: hip_rotation_r, sign: 1}
  knee_extension: {column: knee_angle_r, sign: 1}
  ankle_dorsiflexion: {column: ankle_angle_r, sign: 1}
  subtalar_inversion: {column: subtalar_angle_r, sign: 1}
grf:                    # model axis: {column, sign}, N, force of the ground on the foot
  x: {column: R_ground_force_vz, sign: 1}
  y: {column: R_ground_force_vx, sign: 1}
  z: {column: R_ground_force_vy, sign: 1}
forward_speed: 5.0   # m/s, treadmill belt (run500)
