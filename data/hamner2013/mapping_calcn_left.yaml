# As mapping_left.yaml (left foot mirrored, treadmill at 5 m/s), for the 100 Hz Processed GRF
# files (`run500_grf.mot`), whose columns are named for the foot bodies: ground_force_calcn_l_*.
name: opensim_left_treadmill_5ms_calcn
foot: left
coordinates:            # model coordinate: {column, sign}; angles follow the file's inDegrees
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
grf:                    # model axis: {column, sign}, N, force of the ground on the foot
  x: {column: ground_force_calcn_l_vz, sign: -1}
  y: {column: ground_force_calcn_l_vx, sign: 1}
  z: {column: ground_force_calcn_l_vy, sign: 1}
forward_speed: 5.0   # m/s, treadmill belt (run500)
