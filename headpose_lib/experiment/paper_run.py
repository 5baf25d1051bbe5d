"""`headpose paper` (`make paper`): the paper's experiment at its scale, resumable model by model, into results/paper/.

It generates the `paper` profile corpus (3600 utterances), prepares it and caches its features, then trains
the eleven models of Tables 2-4 (four single-actor BLSTMs and the two combined ones, the prior-motion
models of Table 3, the CVAEs of Table 4) with the paper's window (n = 129, k = 9) and the full protocol of
section 5, and scores each on the held-out test split as it lands. Every model's entry in results.json
records its settings, the commit, the corpus fingerprint, a fingerprint of the training code, its epochs'
times summed (`train_seconds`, over every session that ran it) and the wall time of the process that finished
it (`wall_s`); a model whose entry matches the current settings, code and corpus, and whose shipped checkpoint is
there, is not trained again. The shipped checkpoints (`results/paper/models/<family>-<setup>.pt`) hold
float16 weights and what prediction needs, no optimizer state, and every number is computed from them.
Once all eleven are there, every model is scored again and the evaluation and REPORT.md are written, all by
the current evaluation code (which the code fingerprint leaves out: changing it never retrains).

After the paper's eleven come our two sequence CVAEs (notebook 09, our addition: a latent per segment of
frames with an AR(1) prior, on top of the combined BLSTM of the same setup), then the ten causal models of
notebook 10 (also ours): a unidirectional LSTM per role with a look-ahead of L = 0, 3, 6, 15 and 30 frames,
on the single-actor setups whose offline BLSTMs they are compared with. Each of our families' code
fingerprints adds its own modules, so changing those retrains only its models.
"""

from __future__ import annotations

import json
import subprocess
import time
from dataclasses import asdict, dataclass
from functools import partial
from pathlib import Path

import numpy as np
import torch

from headpose_lib.core import results
from headpose_lib.core.atomic import write_text
from headpose_lib.core.errors import HeadposeError
from headpose_lib.core.paths import REPO_ROOT, corpus_dir, relative
from headpose_lib.corpus.load import load_corpus
from headpose_lib.corpus.prepare import ensure_prepared, ensure_splits, fingerprint
from headpose_lib.evaluation import record
from headpose_lib.experiment import paper_report, paper_scores
from headpose_lib.features.store import ensure_features
from headpose_lib.models import causal, cvae, prior_motion, sequence_cvae, speech_prior
from headpose_lib.models.blstm import BLSTMConfig
from headpose_lib.models.causal import CausalConfig
from headpose_lib.models.cvae import CVAEConfig
from headpose_lib.models.prior_motion import PriorMotionConfig
from headpose_lib.models.registry import SETUPS
from headpose_lib.models.windows import WindowConfig
from headpose_lib.synthetic import truth
from headpose_lib.training import cache, distributed, parallel
from headpose_lib.training.causal import ensure_causal
from headpose_lib.training.checkpoint import load_checkpoint, write_checkpoint
from headpose_lib.training.fingerprint import (CODE, LIVE_CODE, OURS_CODE, PRIOR_CODE, code_fingerprint, family_code,
                                               same_training)
from headpose_lib.training.protocol import TrainConfig
from headpose_lib.training.sequence_cvae import ensure_sequence_cvae
from headpose_lib.training.speech_prior import ensure_speech_prior

RESULTS = results.folder("paper")
FORMAT, VERSION = "headpose-paper-results", 1
# the eleven models: Table 2 (and the two combined BLSTMs of section 7.1), Table 3, Table 4
MODELS = ([("blstm", s) for s in SETUPS] + [("prior_motion", s) for s in prior_motion.SETUPS]
          + [("cvae", s) for s in cvae.SETUPS])
# the causal models of notebook 10's look-ahead curve, after the paper's: family causal_L<L>, one per role
# (L = 6, the operating point of `headpose live`, first; then the ends of the curve, then the rest)
LIVE = [(f"causal_L{L}", s) for L in (6, 0, 30, 3, 15) for s in causal.SETUPS[::-1]]
# our sequence CVAE (notebook 09) beside the paper's, on the same setups, its mean path the combined BLSTM; then
# its speech prior, fitted to the trained CVAE's codes (the CVAE it holds is the one above, unchanged)
OURS = [("sequence_cvae", s) for s in sequence_cvae.SETUPS] + [("speech_prior", s) for s in speech_prior.SETUPS]


@dataclass(frozen=True)
class PaperConfig:
    """The sizes of the paper-scale run; the paper fixes n, k, n_prior, the latent and the protocol, not the rest."""

    n_steps: int = 129            # window n (section 7: 129)
    span_k: int = 9               # span k (section 7: 9)
    train_hop: int = 12           # stride between training windows (notes/sizes.md)
    n_hidden: int = 32            # LSTM units per direction and layer (not in the paper; notes/sizes.md)
    speaker_blstm_hidden: int = 64  # the speaker BLSTMs' units per direction and layer (notes/speaker_width.md)
    n_layers: int = 2             # stacked BLSTM layers (Figure 2 shows a deep BLSTM)
    listener_cvae_layers: int = 1  # the listener CVAE's decoder layers (notes/cvae_depth.md)
    n_motion_hidden: int = 16     # prior-motion BLSTM units (Figure 3)
    n_prior: int = 45             # frames of prior motion (section 7.2)
    n_latent: int = 3             # z dimensions (section 7.3)
    n_encoder_hidden: int = 32    # CVAE encoder units
    beta: float = 1.0             # KL weight
    batch_size: int = 128         # windows per batch
    # float32 throughout: a run resumed over many sessions must train each model the same way on every machine,
    # and bfloat16 autocast ("bf16", bench/bench_autocast.py) needs a CPU with bfloat16 support (AMX or AVX512-BF16)
    autocast: str | None = None
    patience: int = 5             # section 5
    max_epochs: int | None = None  # None: the protocol runs to its end (section 5); a cap only for tests
    seed: int = 0
    n_samples: int = 16           # CVAE samples per test utterance
    n_alternatives: int = 16      # generator alternatives per test utterance (floor, ceiling, conditional mean)
    n_boot: int = 200             # bootstrap resamples of the test utterances

    def train_config(self) -> TrainConfig:
        """The protocol of section 5, run to its end (no epoch cap)."""
        return TrainConfig(patience=self.patience, max_epochs=self.max_epochs, seed=self.seed, autocast=self.autocast)

    def hidden_of(self, family: str, setup: str) -> int:
        """A model's LSTM units per direction: the speaker BLSTMs' own width, n_hidden for every other model."""
        return self.speaker_blstm_hidden if is_speaker_blstm(family, setup) else self.n_hidden

    def layers_of(self, family: str, setup: str) -> int:
        """A CVAE's decoder layers: the listener CVAE's own depth, n_layers for the speaker's."""
        return self.listener_cvae_layers if is_listener_cvae(family, setup) else self.n_layers

    def training_settings(self, family: str | None = None, setup: str | None = None) -> dict:
        """The fields that define a trained model (not the evaluation's sample counts; the speaker BLSTMs' width
        and the listener CVAE's depth only for them, so that changing one trains only them again)."""
        out = {k: v for k, v in asdict(self).items() if k not in ("n_samples", "n_alternatives", "n_boot")}
        if family is not None and not is_speaker_blstm(family, setup):
            out.pop("speaker_blstm_hidden")
        if family is not None and not is_listener_cvae(family, setup):
            out.pop("listener_cvae_layers")
        return out


def is_speaker_blstm(family: str, setup: str | None) -> bool:
    """Whether a model is one of the speaker BLSTMs of Table 2 (single actor or combined)."""
    return family == "blstm" and setup in SETUPS and SETUPS[setup][0] == "speaker"


def is_listener_cvae(family: str, setup: str | None) -> bool:
    """Whether a model is the paper's listener CVAE of Table 4."""
    return family == "cvae" and setup in SETUPS and SETUPS[setup][0] == "listener"


def commit() -> str:
    """The checkout's commit, with '+changes' when the working tree differs from it."""
    def git(*a):
        return subprocess.run(["git", *a], cwd=REPO_ROOT, capture_output=True, text=True).stdout.strip()
    head = git("rev-parse", "--short=12", "HEAD") or "unknown"
    return head + ("+changes" if git("status", "--porcelain", "--", "headpose_lib") else "")


def ensure_paper_corpus(corpus, seed: int = 0) -> Path:
    """The paper profile corpus at `corpus`, generated there first if the folder holds none; one that another
    version of the generator made is refused before anything is trained (the corpus fingerprint covers the turns,
    not the motion, and the evaluation reads the generator's truth)."""
    from headpose_lib.synthetic.generator import generate
    root = corpus_dir(corpus)
    if not (root / "corpus.json").is_file():
        generate(root, "paper", seed)
    truth.check_version(load_corpus(root))
    return root


def lookahead_of(family: str) -> int | None:
    """L of a causal_L<L> family, None for the paper's families."""
    return int(family[len("causal_L"):]) if family.startswith("causal_L") else None


def train_model(corpus, family: str, setup: str, cfg: PaperConfig, progress: bool = True, base=None):
    """One model of the run, trained (or resumed, or loaded) through the checkpoint cache.

    base: for a speech prior, the (model, checkpoint) of the sequence CVAE it is fitted to; None trains that first.
    """
    tcfg = cfg.train_config()
    if lookahead_of(family) is not None:  # as many units as the BLSTM's two directions together
        w = WindowConfig(n_steps=cfg.n_steps, span_k=1, hop=cfg.train_hop)
        m = CausalConfig(n_hidden=2 * cfg.n_hidden, n_layers=cfg.n_layers, lookahead=lookahead_of(family))
        return ensure_causal(corpus, setup, w, m, tcfg, cfg.batch_size, progress=progress)
    if family == "blstm":
        w = WindowConfig(n_steps=cfg.n_steps, span_k=cfg.span_k, hop=cfg.train_hop)
        m = BLSTMConfig(n_hidden=cfg.hidden_of(family, setup), n_layers=cfg.n_layers, span_k=cfg.span_k)
        return cache.ensure_blstm(corpus, setup, w, m, tcfg, cfg.batch_size, progress)
    if family == "sequence_cvae":  # on top of the combined BLSTM of the setup with n_hidden units (trained first, or loaded)
        w = WindowConfig(n_steps=cfg.n_steps, span_k=cfg.span_k, hop=cfg.train_hop)
        mean = cache.ensure_blstm(corpus, setup, w, BLSTMConfig(n_hidden=cfg.n_hidden, n_layers=cfg.n_layers,
                                                               span_k=cfg.span_k), tcfg, cfg.batch_size, progress)
        m = sequence_cvae.SequenceCVAEConfig(n_latent=cfg.n_latent, n_hidden=cfg.n_hidden, n_layers=cfg.n_layers,
                                             n_encoder_hidden=cfg.n_encoder_hidden, span_k=cfg.span_k,
                                             mean_hidden=cfg.n_hidden, mean_layers=cfg.n_layers)
        return ensure_sequence_cvae(corpus, setup, w, m, tcfg, cfg.batch_size, cfg.beta, mean, progress)
    if family == "speech_prior":  # fitted to the codes of the setup's sequence CVAE (given, else trained first or loaded)
        return ensure_speech_prior(corpus, setup, base or train_model(corpus, "sequence_cvae", setup, cfg, progress),
                                   cfg.n_hidden, tcfg, cfg.batch_size, progress)
    if family == "prior_motion":
        w = WindowConfig(n_steps=cfg.n_steps, span_k=1, hop=cfg.train_hop)
        m = PriorMotionConfig(n_hidden=cfg.n_hidden, n_layers=cfg.n_layers, n_motion_hidden=cfg.n_motion_hidden,
                              n_prior=cfg.n_prior)
        return cache.ensure_prior_motion(corpus, setup, w, m, tcfg, cfg.batch_size, progress)
    w = WindowConfig(n_steps=cfg.n_steps, span_k=cfg.span_k, hop=cfg.train_hop)
    m = CVAEConfig(n_latent=cfg.n_latent, n_hidden=cfg.n_hidden, n_layers=cfg.layers_of(family, setup),
                   n_encoder_hidden=cfg.n_encoder_hidden, span_k=cfg.span_k)
    return cache.ensure_cvae(corpus, setup, w, m, tcfg, cfg.batch_size, cfg.beta, progress)


def ship(ckpt_path: Path, target: Path) -> Path:
    """A small copy of a best.pt for results/: float16 weights, no optimizer state, loadable by load_model."""
    ckpt = load_checkpoint(ckpt_path)
    ckpt["state_dict"] = {k: v.half() if v.is_floating_point() else v for k, v in ckpt["state_dict"].items()}
    ckpt["optimizer"] = None
    ckpt.pop("rng", None)
    target.parent.mkdir(parents=True, exist_ok=True)
    write_checkpoint(target, ckpt)
    return target


def model_path(out: Path, family: str, setup: str) -> Path:
    """Where a shipped model lives."""
    return out / "models" / f"{family}-{setup}.pt"


def shipped_model(out: Path, family: str, setup: str, run_folder: str):
    """A shipped model and its checkpoint, whose path names the run folder it was trained in.

    What is fitted to a committed model (a speech prior to its CVAE) reads these weights, the ones the
    evaluation scores, so that a fresh clone need not train the model again; the run folder keys the fit.
    """
    model, ckpt = cache.load_model(model_path(out, family, setup))
    ckpt["path"] = str(Path(run_folder) / "best.pt")
    return model, ckpt


def resolve_model(name: str, out: Path | None = None, lookahead: int | None = None) -> Path:
    """`paper:<setup>` (the BLSTM), `paper:<family>/<setup>` or `paper:causal/<setup>` (look-ahead 6 unless given)."""
    out = RESULTS if out is None else out
    spec = name.split(":", 1)[1]
    family, setup = spec.split("/", 1) if "/" in spec else ("blstm", spec)
    if family == "causal":
        family = f"causal_L{6 if lookahead is None else lookahead}"
    elif lookahead is not None:
        raise HeadposeError(None, f"--lookahead {lookahead}: {name} is a bidirectional model; use paper:causal/<setup>")
    path = model_path(out, family, setup)
    if (family, setup) not in MODELS + OURS + LIVE:
        causal_names = sorted({f"paper:causal/{s}" for _, s in LIVE})
        raise HeadposeError(None, f"no paper model {name!r}" + (f" with look-ahead {lookahead}" if lookahead is not None
                                  else "") + f": choose from {sorted(f'paper:{f}/{s}' for f, s in MODELS + OURS)} (or "
                                  f"paper:<setup> for the BLSTM), or {causal_names} with --lookahead "
                                  f"{' '.join(map(str, causal.LOOKAHEADS))}")
    if not path.is_file():
        raise HeadposeError(path, f"the paper model {name} is not trained yet: run `make paper`")
    return path


def load_results(out: Path = RESULTS) -> dict:
    """results.json, or an empty record of the current format."""
    path = out / "results.json"
    if not path.is_file():
        return {"format": FORMAT, "version": VERSION, "models": {}}
    res = json.loads(path.read_text())
    if (res.get("format"), res.get("version")) != (FORMAT, VERSION):
        raise HeadposeError(path, f"format {res.get('format')} version {res.get('version')}, expected {FORMAT} {VERSION}")
    return res


def save_results(res: dict, out: Path = RESULTS) -> None:
    """Write results.json atomically."""
    out.mkdir(parents=True, exist_ok=True)
    write_text(out / "results.json", json.dumps(res, indent=1, sort_keys=False, default=float) + "\n")


def in_run_order(models: dict) -> dict:
    """results.json's models in the order the run trains them (the paper's, ours, the causal ones), others after."""
    order = {f"{f}/{s}": i for i, (f, s) in enumerate(MODELS + OURS + LIVE)}
    return dict(sorted(models.items(), key=lambda kv: order.get(kv[0], len(order))))


def staleness(entry: dict | None, cfg: PaperConfig, corpus_fp: str | None, code_fp: str, path: Path) -> str | None:
    """Why a model's recorded entry does not stand for the current settings, corpus and code (`same_training`),
    or None where it does."""
    if not entry:
        return "not yet"
    if not path.is_file():
        return "checkpoint missing"
    if entry.get("settings") != cfg.training_settings(entry.get("family"), entry.get("setup")):
        return "other settings"
    if entry.get("corpus_fingerprint") != corpus_fp:
        return "other corpus"
    if not same_training(entry.get("code_fingerprint"), code_fp):
        return "older training code"
    return None


def is_current(entry: dict | None, cfg: PaperConfig, corpus_fp: str, code_fp: str, path: Path) -> bool:
    """Whether a model's recorded entry still stands for the current settings, corpus and code."""
    return staleness(entry, cfg, corpus_fp, code_fp, path) is None


def code_fingerprints() -> dict:
    """The fingerprint of each family's training code (files -> fingerprint), computed once for a whole record."""
    return {files: code_fingerprint(files) for files in (CODE, LIVE_CODE, OURS_CODE, PRIOR_CODE)}


def fingerprint_of(family: str, fps: dict) -> str:
    """The code fingerprint that a model of this family records (fps: files -> fingerprint, computed once a run)."""
    return fps[family_code(family)]


def run(corpus=None, out: Path = RESULTS, cfg: PaperConfig = PaperConfig(), only: list[str] | None = None,
        evaluate: bool = True, progress: bool = True, on_model=None, live: bool = True,
        device: str | None = None, jobs: int = 1) -> dict:
    """Train every model not yet current, score each as it lands, then write the whole evaluation and report.

    device: cpu, cuda or cuda:N (None: `distributed.on_device`'s, else cuda if present); it enters no run key.
    Under torchrun every rank trains each model with the others; rank 0 alone ships, scores and records them.
    jobs: models trained at once on the CPU, each in a worker process of one thread (`training.parallel.Ahead`); this
    process still ships, scores and records them one by one, in the run's order.
    """
    dev = distributed.check_device(device) or distributed.default_device()
    check_precision(cfg, dev)
    if jobs < 1 or (jobs > 1 and (device_kind(dev) != "cpu" or distributed.world()[1] > 1)):
        raise HeadposeError(None, f"--jobs {jobs}: give 1 or more, and more than 1 only on the CPU of one process "
                                  f"(here device {dev}, {distributed.world()[1]} ranks)")
    with distributed.on_device(dev):
        return _run(corpus, out, cfg, only, evaluate, progress, on_model, live, jobs)


def needs(family: str, setup: str) -> tuple[str, str] | None:
    """The model whose result a model's training reads: a speech prior its sequence CVAE's shipped weights, a
    sequence CVAE the combined BLSTM's checkpoint folder (the listener's is Table 2's own)."""
    return {"speech_prior": ("sequence_cvae", setup), "sequence_cvae": ("blstm", setup)}.get(family)


def train_ahead(corpus: str, family: str, setup: str, cfg: PaperConfig, out: str, base_folder: str | None) -> None:
    """One model trained into the checkpoint cache in a worker (`run(jobs=...)`); the run loads it from there.

    base_folder: the run folder of the shipped sequence CVAE a speech prior is fitted to, as the run would pass it.
    """
    base = shipped_model(Path(out), "sequence_cvae", setup, base_folder) if base_folder else None
    train_model(corpus, family, setup, cfg, False, base)


def cpu_has_bf16() -> bool:
    """Whether torch's oneDNN has bfloat16 kernels on this CPU (AMX or AVX512-BF16)."""
    return bool(torch.ops.mkldnn._is_mkldnn_bf16_supported())


def device_kind(device) -> str:
    """cpu or cuda: the kind of a device, or of the one a run picks where none is given."""
    return torch.device(device).type if device else ("cuda" if torch.cuda.is_available() else "cpu")


def check_precision(cfg: PaperConfig, device) -> None:
    """Refuse, before anything is made, bfloat16 autocast on a CPU whose oneDNN has no bfloat16 kernels (its LSTM
    would fail at the first batch with 'could not create a primitive descriptor')."""
    if cfg.autocast == "bf16" and device_kind(device) == "cpu" and not cpu_has_bf16():
        raise HeadposeError(None, "autocast 'bf16': this CPU has no bfloat16 support (AMX or AVX512-BF16) for "
                                  "torch's LSTM; train in float32 (autocast None)")


def _run(corpus, out: Path, cfg: PaperConfig, only, evaluate: bool, progress: bool, on_model, live: bool,
         jobs: int = 1) -> dict:
    """`run` on this process (one of torchrun's ranks, or the only one)."""
    lead = distributed.world()[0] == 0
    root = distributed.lead_only(ensure_paper_corpus, corpus or REPO_ROOT / "data" / "paper", cfg.seed)
    distributed.prepare_first(root)
    prepared, store, split = ensure_prepared(root), ensure_features(root), ensure_splits(root)
    corpus_fp = fingerprint(load_corpus(root))
    fps = code_fingerprints()
    res = load_results(out)
    res["corpus"] = {"path": relative(root), "fingerprint": corpus_fp, "splits": split.counts()}
    todo = [(f, s) for f, s in MODELS + OURS + (LIVE if live else []) if only is None or f"{f}/{s}" in only or s in only]

    def current(family, setup):
        return is_current(res["models"].get(f"{family}/{setup}"), cfg, corpus_fp, fingerprint_of(family, fps),
                          model_path(out, family, setup))

    def base_folder(family, setup):  # a speech prior's committed CVAE, fitted to as shipped, not trained again
        current_cvae = family == "speech_prior" and current("sequence_cvae", setup)
        return res["models"][f"sequence_cvae/{setup}"]["run_folder"] if current_cvae else None

    t_run, done = time.perf_counter(), 0
    ahead = None
    if jobs > 1:  # trained ahead in workers, in the run's order; what a model reads of another waits until it is recorded
        queue = [m for m in todo if not current(*m)]

        def job(m):
            return partial(train_ahead, str(root), *m, cfg, str(out), base_folder(*m))

        def ready(m):
            pre = needs(*m)
            return pre is None or pre not in queue or current(*pre)

        ahead = parallel.Ahead(jobs, queue, job, ready)
    try:
        for family, setup in todo:
            res = distributed.lead_only(lambda: res)  # rank 0's record (with the model it scored last) on every rank
            key, path = f"{family}/{setup}", model_path(out, family, setup)
            if current(family, setup):
                if lead:
                    print(f"{key}: current (trained in {res['models'][key]['train_seconds'] / 60:.1f} min), "
                          "not trained again")
                continue
            left = len([m for m in todo if not current(*m)])
            eta = (time.perf_counter() - t_run) / done * left if done else None
            if lead:
                print(f"== {key}: training ({left} models to go" + (f", about {eta / 60:.0f} min left)" if eta else ")"),
                      flush=True)
            folder = base_folder(family, setup)
            base = shipped_model(out, "sequence_cvae", setup, folder) if folder else None
            t0 = time.perf_counter()
            wall = ahead.wait((family, setup)) if ahead is not None else None  # trained in a worker, loaded below
            _, ckpt = train_model(root, family, setup, cfg, progress, base)
            wall = time.perf_counter() - t0 if wall is None else wall
            if not lead:  # rank 0 alone ships, scores and records
                done += 1
                continue
            ship(Path(ckpt["path"]), path)
            h = ckpt["history"]
            res["models"][key] = {
                "family": family, "setup": setup, "role": SETUPS[setup][0],
                "settings": cfg.training_settings(family, setup),
                "commit": commit(), "corpus_fingerprint": corpus_fp, "code_fingerprint": fingerprint_of(family, fps),
                "wall_s": round(wall, 1), "train_seconds": round(sum(r["seconds"] for r in h), 1), "epochs": len(h),
                "best_epoch": int(np.argmin([r["val_loss"] for r in h])) + 1, "best_val_loss": float(ckpt["val_loss"]),
                "stopped": ckpt.get("training", {}).get("stopped"), "train_windows_per_epoch": None,
                "threads": 1 if ahead is not None else torch.get_num_threads(),
                "checkpoint": str(path.relative_to(out)), "checkpoint_bytes": path.stat().st_size,
                "run_folder": Path(ckpt["path"]).parent.name,
                "test": paper_scores.score_model(root, prepared, store, split, family, setup, path, cfg),
            }
            res["models"][key]["train_windows_per_epoch"] = paper_scores.windows_per_epoch(prepared, split, family,
                                                                                           setup, cfg)
            res["models"] = in_run_order(res["models"])  # a model trained again keeps its place in the report
            save_results(res, out)
            done += 1
            print(f"{key}: {len(h)} epochs in {wall / 60:.1f} min, best validation loss {ckpt['val_loss']:.4f}",
                  flush=True)
            if on_model is not None:
                on_model(key, res)
    finally:
        if ahead is not None:
            ahead.close()
    if not lead:
        return res
    stale = [f"{f}/{s}" for f, s in MODELS if not current(f, s)]
    if evaluate and stale:  # never an evaluation of models trained on another corpus, code or settings
        print(f"no evaluation yet: {len(stale)} of the paper's {len(MODELS)} models are not current ({', '.join(stale)})")
    if evaluate and not stale:
        present = MODELS + [m for m in OURS + LIVE if current(*m)]
        for family, setup in present:  # every model scored again by the code that writes the evaluation beside it
            res["models"][f"{family}/{setup}"]["test"] = paper_scores.score_model(root, prepared, store, split, family, setup,
                                                                               model_path(out, family, setup), cfg)
        res["evaluation"] = paper_scores.evaluate_all(root, prepared, store, split,
                                                    {m: model_path(out, *m) for m in present if m not in LIVE}, cfg)
        res["evaluated_at_commit"] = commit()
        write_derived(res, out)
    return res


def write_derived(res: dict, out: Path) -> None:
    """What follows from the scored models alone: their order, the look-ahead curve, results.json and REPORT.md."""
    res["models"] = in_run_order(res["models"])
    res["live"] = record.lookahead_curve(res)
    save_results(res, out)
    paper_report.write_report(res, out)


def rewrite_report(out: Path = RESULTS) -> dict:
    """REPORT.md, its figures and the look-ahead curve written again from results.json; nothing trained or scored."""
    res = load_results(out)
    if "evaluation" not in res:
        raise HeadposeError(out / "results.json", "no evaluation yet: run `make paper` to the end first")
    write_derived(res, out)
    return res
