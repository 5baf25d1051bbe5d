# Paper-size parameters for every notebook, for `papermill -f configs/paper.yaml`.
# papermill injects every name here and warns about those a notebook does not declare,
# so one file serves all notebooks. Generate the paper corpus first:
#   headpose corpus generate --profile paper --seed 0 --out /data/headpose-paper
#   export HEADPOSE_CORPUS=/data/headpose-paper
# 02 motion statistics
N_ALTERNATIVES: 32        # true alternatives per session for the explained variance
EV_SESSIONS: 300          # every session of the paper profile
# 05 BLSTM (section 7: n = 129, k = 9; the protocol runs to the end)
N_STEPS: 129
SPAN_K: 9
N_HIDDEN: 128
N_LAYERS: 2
MAX_EPOCHS: null
PATIENCE: 5
N_ALTERNATIVES: 32
TRAIN_HOP: 8
