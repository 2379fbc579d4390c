# Base study of the loom's one-at-a-time sensitivity study (docs/loom.md §5.9): the variant `quick`
# of models/loom.bg, run as it is here for the nominal point. models/loom_sensitivity.py adds, for
# each estimated parameter of models/data/loom_parameters.csv, a sweep over its (low, high) range
# and runs each of those studies with `bgdsl batch`:
#     python models/loom_sensitivity.py
model: loom.bg
variants: [quick]
output: ../out/loom_sensitivity/nominal
jobs: 2
job_timeout: 5 min
