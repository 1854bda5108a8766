# The super-twisting law's declared defaults are these gains rounded to 4 digits (laws/super_twisting/README.md);
# "nominal" below is the hand-picked set the law had before this study.
# Gains tuned by study 'tune_super_twisting' (seed 11): training cost 0.0314595 (nominal 0.617492) over 32 runs;
# held-out validation cost 0.0411331 (nominal 0.648265) over 100 runs.
# Load with: ./heli offline --gains tuned_gains.yaml  (or ./heli run --gains ...)
controller:
  law: super_twisting
  k1: [0.011829969838401677, 0.12717832470118529, 3.40650710068428]
  k2: [2.914491397844273, 6.556989817081488, 9.21163358912538]
  k3: [1.756255814555863, 2.1581047797450856, 3.9722868152158983]
  k4: [13.582443211440173, 9.590647022165681, 17.437599319266845]
