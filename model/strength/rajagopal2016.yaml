# Strength law for model/mclean2003.yaml: Fmax of each muscle from MRI muscle volumes of young
# healthy adults, as in the OpenSim model of Rajagopal et al. (2016, IEEE Trans Biomed Eng
# 63:2068-2079), whose Fmax = 60 N/cm^2 x muscle volume / optimal fibre length, the volumes
# being Handsfield et al.'s (2014, J Biomech 47:631-638) fractions of the total lower-limb
# muscle volume V = 47.05 m h + 1289.6 cm^3 (m in kg, h in m).
#
# Values: right-leg max_isometric_force of Rajagopal2015.osim (opensim-org/opensim-models,
# Models/RajagopalModel/Rajagopal2015.osim, commit 11a6203a72121626851d76f214c23c85f30705c7),
# summed over the muscles that each lumped muscle of mclean2003.yaml stands for. Its generic
# subject: 75.337 kg (the sum of its body masses), 1.70 m (the height its scaling helper
# states); 47.05 x 75.337 x 1.70 + 1289.6 = 7315.4 cm^3 reproduces its Fmax values.
#
# `stance scale --strength-table` gives each muscle
#     Fmax = fmax_N x V(mass, height) / V(reference) x reference height / height
# (muscle volume follows the subject's m h by Handsfield's regression; fibre length follows
# height, as the scaling of lce_opt does), in place of the reference model's scaled Fmax.
# Not in any lumped muscle: piriformis (1029.8 N), sartorius (249.4 N), flexor digitorum and
# hallucis longus (423.2, 907.8 N), extensor digitorum and hallucis longus (603.5, 285.9 N).
description: Rajagopal et al. (2016) Fmax from Handsfield et al. (2014) muscle volumes, lumped to the 16 muscles of McLean et al. (2003)
reference_subject: {mass_kg: 75.337, height_m: 1.70}
total_volume_cm3: {per_kg_m: 47.05, constant: 1289.6}
fmax_N:
  iliopsoas: 2447.931            # iliacus 1021.141 + psoas 1426.790
  hip_extensors: 3337.584        # gluteus maximus 1-3
  hip_adductors: 4213.111        # adductor brevis, longus, magnus (4 parts), gracilis
  hip_abductors: 4356.604        # gluteus medius 1-3, minimus 1-3, tensor fasciae latae
  rectus_femoris: 2191.741
  vastus_lateralis: 5148.767
  vastus_medialis: 2747.823
  vastus_intermedius: 1697.361
  biceps_femoris_long: 1313.184
  biceps_femoris_short: 557.115
  hamstrings: 2792.282           # semimembranosus 2200.987 + semitendinosus 591.295
  gastrocnemius: 4690.574        # medial 3115.515 + lateral 1575.059
  soleus: 6194.843
  tibialis_posterior: 1730.154
  tibialis_anterior: 1227.452
  peroneals: 1636.573            # brevis 521.202 + longus 1115.371
