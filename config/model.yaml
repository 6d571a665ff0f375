# The lobe model alone (`snakemake --configfile config/model.yaml`): its sweep (model.* of
# config/config.yaml), the model file results/model/lobe_model.h5 and its cross-validation in
# results/model/check/, with the default sweep and the studies off. About 40 minutes on 2 cores.
model:
  enabled: true
pencil:
  enabled: false
point:
  enabled: false
convergence:
  enabled: false
lobe_errors:
  enabled: false
extremes:
  enabled: false
render:
  enabled: false
validate:
  enabled: false
summarize:
  enabled: false
