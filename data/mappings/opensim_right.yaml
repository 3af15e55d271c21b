# Which data column is which model variable, for OpenSim gait2392 / Rajagopal coordinate
# names (inverse-kinematics .mot) and OpenSim ground-reaction .mot files, right support foot.
# OpenSim ground frame: X forward, Y up, Z right. Model frame: x right, y anterior, z up.
# So model x = OpenSim Z, model y = OpenSim X, model z = OpenSim Y. OpenSim's pelvis
# sequence tilt (Z), list (X), rotation (Y) is the model's somersault (x), tilt (y), twist (z);
# OpenSim's hip, knee (flexion negative), ankle and subtalar signs equal the model's.
name: opensim_right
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
