# Paper-size parameters for every notebook, for `papermill -f configs/paper.yaml`.
# papermill injects every name here and warns about those a notebook does not declare,
# so one file serves all notebooks. Generate the paper corpus first:
#   headpose corpus generate --profile paper --seed 0 --out data/paper
#   export HEADPOSE_CORPUS=data/paper   # relative paths are taken from the repository root
# The sizes the paper leaves open are those of `make paper` (headpose_lib/experiment/paper_run.py, PaperConfig;
# results/paper/REPORT.md says why), which tests/test_notebooks.py keeps them to. The notebooks' one
# N_HIDDEN serves every model; `make paper` gives its speaker BLSTMs 64 units and its listener CVAE a
# 1-layer decoder besides.
# 02 motion statistics (N_ALTERNATIVES, below, is shared with 05, 07 and 09)
EV_SESSIONS: 300          # every session of the paper profile
# 05 BLSTM (section 7: n = 129, k = 9; the protocol runs to the end)
N_STEPS: 129
SPAN_K: 9
N_HIDDEN: 32
N_LAYERS: 2
BATCH_SIZE: 128
MAX_EPOCHS: null
PATIENCE: 5
TRAIN_HOP: 12
N_ALTERNATIVES: 32        # true alternatives per session or utterance (02, 05, 07, 09)
# 06 prior motion (section 7.2: 45 frames of prior motion); shares N_STEPS, N_HIDDEN, MAX_EPOCHS, PATIENCE
N_PRIOR: 45
N_MOTION_HIDDEN: 16
ROLLOUT_HOP: 64
BLSTM_SPAN_K: 9
BLSTM_HIDDEN: 32
LONG_SECONDS: 300
# 07 CVAE (section 7.3: z in 3 dimensions), and 09, our sequence CVAE
N_LATENT: 3
N_ENCODER_HIDDEN: 32
BETA: 1.0
N_SAMPLES: 16
SEQUENCE_HOP: 12          # 09: our sequence CVAE's stride, the paper run's one stride
# 10 live head: the causal models' stride (shares N_STEPS, N_HIDDEN, MAX_EPOCHS, PATIENCE, TRAIN_HOP)
CAUSAL_HOP: 12
