# Hamner & Delp (2013) running at 5 m/s: the three subjects with full-rate GRF, MEASURED
# (see README.md), fitted with ONE setting: the reference model scaled to each subject with
# the strength law of model/strength/rajagopal2016.yaml (no hand factor), the paper's 61
# parameters plus a strength factor per control group and the sole's stiffness and damping
# factors (`stance fit --free strength,sole`), CMA-ES then a Levenberg-Marquardt refinement
# (`--refine lm`), the same budget and seed.
#   stance study data/hamner2013/study.yaml --out results/study
description: Hamner & Delp (2013) running at 5.0 m/s, subjects 01, 08 and 10, both feet pooled (measured)
model: ../../model/mclean2003.yaml
strength_table: ../../model/strength/rajagopal2016.yaml
fit:
  method: cmaes
  max_evaluations: 11000       # 8,000 CMA-ES, then 3,000 Levenberg-Marquardt
  seed: 1
  free: [strength, sole]
  refine: lm
  refine_evaluations: 3000
subjects:
  - {name: subject01, mass_kg: 72.84, height_m: 1.768, dataset: dataset_both_feet.yaml}
  - {name: subject08, mass_kg: 82.37, height_m: 1.789, dataset: subject08_both_feet.yaml}
  - {name: subject10, mass_kg: 69.26, height_m: 1.703, dataset: subject10_both_feet.yaml}
