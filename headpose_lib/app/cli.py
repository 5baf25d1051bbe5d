"""The `headpose` command: make, import, check and prepare corpora; train models; predict head motion from speech."""

from __future__ import annotations

import argparse
import collections
import contextlib
import os
import sys
import time
from pathlib import Path

from headpose_lib.core.conventions import FPS
from headpose_lib.core.errors import HeadposeError
from headpose_lib.core.paths import from_cwd, from_here
from headpose_lib.core.sizes import CI


def _generate(args) -> None:
    """headpose corpus generate"""
    from headpose_lib.synthetic.generator import PROFILES, generate
    if args.profile not in PROFILES:
        raise HeadposeError(None, f"unknown profile {args.profile!r}: choose from {sorted(PROFILES)}")
    styles = None
    if args.nod_lead is not None:  # a counterfactual world: every speaker gesture peaks nod_lead before its accent
        from dataclasses import replace
        from headpose_lib.synthetic.generator import DEFAULT_STYLES
        if not -1.0 <= args.nod_lead <= 1.0:
            raise HeadposeError(args.out, f"--nod-lead {args.nod_lead}: give seconds between -1 and 1")
        styles = {a: replace(st, nod_lead=args.nod_lead) for a, st in DEFAULT_STYLES.items()}
    t0 = time.perf_counter()
    out = generate(args.out, args.profile, args.seed, styles=styles, overwrite=args.overwrite)
    print(f"wrote the {args.profile} corpus (seed {args.seed}) to {from_here(out)} in {time.perf_counter() - t0:.1f} s")


def _prepare(args) -> None:
    """headpose corpus prepare"""
    from headpose_lib.corpus.centre import prepare_corpus
    t0 = time.perf_counter()
    p = prepare_corpus(args.dir, args.centre, z_threshold=args.z_threshold, force=args.force)
    kept = [r["kept"] for r in p.table]

    def removal(row: dict) -> tuple[str, str]:
        """What removed an utterance, (one, many): an outlier track's kind, or no usable track."""
        flagged = [w.split()[1] for w in row["reason"].split("; ") if " z=" in w]  # "speaker A z=16.2": actor A
        if not flagged:  # its tracks are missing or hold invalid frames
            return "without a usable track", "without a usable track"
        if any((p.corpus_root / "sessions" / row["session"] / f"landmarks_{a}.npy").is_file() for a in flagged):
            return "failed reconstruction", "failed reconstructions"  # landmarks that Procrustes turned into a pose
        return "outlier pose track", "outlier pose tracks"  # a tracker's pose, taken as it is

    removed = collections.Counter(removal(r) for k, r in zip(kept, p.table) if k == "0")
    serves = {"both roles": kept.count("1"), "the speaker role only": kept.count("speaker"),
              "the listener role only": kept.count("listener")}
    print(f"prepared {len(p.table)} utterances into {from_here(p.root)} in {time.perf_counter() - t0:.1f} s: "
          + ", ".join(f"{n} serve {what}" for what, n in serves.items() if n)
          + f"; {kept.count('0')} removed"
          + (" (" + ", ".join(f"{n} {many if n > 1 else one}" for (one, many), n in sorted(removed.items()))
             + ")" if removed else ""))
    if args.centre == "session":
        print(f"poses centred on each session's median pose per actor; the references are in "
              f"{from_here(p.root / 'centre.json')}")


def _predict(args) -> None:
    """headpose predict"""
    from headpose_lib.app.export import metadata_path
    from headpose_lib.app.predict import check_amplitude, checkpoint_path, parse_channel, predict_file
    t0 = time.perf_counter()
    check_amplitude(args.amplitude)
    model = args.model or (f"paper:speech_prior/{args.role}_AB" if args.samples > 1 else f"paper:{args.role}_AB")
    if model.startswith("paper:"):  # a shipped model of results/paper/ by its short name
        from headpose_lib.experiment.paper_run import RESULTS, model_path
        if args.model is None and args.samples > 1 and not model_path(RESULTS, "speech_prior", f"{args.role}_AB").is_file():
            model = f"paper:cvae/{args.role}_AB"  # our CVAE of this role not shipped yet (`make paper` trains it)
            print(f"note: paper:speech_prior/{args.role}_AB is not shipped yet; sampling the paper's CVAE, {model}",
                  file=sys.stderr)
    path = checkpoint_path(model, args.lookahead)
    written, rot, meta = predict_file(args.speech, path, args.role, args.out, args.samples, args.seed,
                                      parse_channel(args.channel), args.prior, progress=not args.quiet,
                                      lookahead=args.lookahead, amplitude=args.amplitude, relative=args.relative,
                                      recentre=args.recentre, model_name=model)
    shift = ", ".join(f"{v:+.2f}" for v in meta["shift_deg"])
    moved = {"none": "its mean as predicted", "relative": f"relative to the model's rest (moved by {shift} degrees)",
             "recentre": f"its mean moved to that of {from_here(args.recentre or '')} (by {shift} degrees)"}
    shown = model if model.startswith("paper:") else from_here(path)  # a file as the user would name it
    print(f"model: {shown}" + ("" if shown == from_here(path) else f" ({from_here(path)})")
          + f", a {meta['family']} model of {meta['setup'] or 'the ' + args.role}")
    print(f"wrote {rot.shape[1]} frames ({rot.shape[1] / FPS:.1f} s at 59.94 fps) of the {args.role}'s "
          f"head, {rot.shape[0]} sample(s), amplitude x{meta['amplitude']:g}, {moved[meta['centring']]}, to "
          f"{', '.join(map(from_here, written))} in {time.perf_counter() - t0:.2f} s"
          + ("" if args.out.suffix.lower() == ".npz" else f"; the metadata is in {from_here(metadata_path(args.out))}"))


def _train(args) -> None:
    """headpose train, on one process or on each of the processes torchrun starts (training/distributed.py)"""
    from headpose_lib.training.distributed import session
    with session(args.device) as (rank, _):
        _train_process(args, lead=rank == 0)


def _train_process(args, lead: bool) -> None:
    """headpose train on this process; the lead (rank 0, or the only process) makes the corpus first and reports."""
    from headpose_lib.core.paths import corpus_dir
    from headpose_lib.synthetic.generator import ensure_corpus
    from headpose_lib.training.cache import train_family
    from headpose_lib.training.causal import train_causal
    from headpose_lib.training.distributed import lead_only, prepare_first
    from headpose_lib.training.lazy import train_lazy
    from headpose_lib.training.sequence_cvae import train_sequence_cvae
    from headpose_lib.training.speech_prior import train_speech_prior
    corpus = lead_only(ensure_corpus, corpus_dir(args.corpus))  # the default synthetic corpus is generated if missing
    prepare_first(corpus)
    t0 = time.perf_counter()
    if args.init is not None and args.lazy_windows:
        raise HeadposeError(None, "--lazy-windows trains from scratch; fine-tuning (--init) cuts its windows in memory")
    if args.init is not None:  # fine-tuning: the init model's architecture, sizes must agree (training/finetune.py)
        from headpose_lib.app.predict import checkpoint_path
        from headpose_lib.training.finetune import finetune
        init = checkpoint_path(args.init, args.lookahead if args.family == "causal" else None)  # as predict --model
        path, ckpt = finetune(corpus, args.family, args.setup, init, n_steps=args.n_steps,
                              span_k=args.span_k, n_hidden=args.hidden, n_layers=args.layers, lookahead=args.lookahead,
                              hop=args.hop, batch_size=args.batch_size, max_epochs=args.max_epochs,
                              patience=args.patience, seed=args.seed)
        h = ckpt["history"]
        if lead:
            print(f"{args.family} {args.setup} fine-tuned from {args.init}: {len(h)} epochs, best validation loss "
                  f"{min(r['val_loss'] for r in h):.4g}; checkpoint {from_here(path)} "
                  f"({time.perf_counter() - t0:.0f} s)")
        return
    ci = {"n_steps": CI.n_steps, "span_k": CI.span_k, "hop": CI.hop_for(args.family), "hidden": CI.n_hidden,
          "layers": CI.n_layers, "batch_size": CI.batch_size}  # the defaults of a run from scratch
    for name, value in ci.items():
        if getattr(args, name) is None:
            setattr(args, name, value)
    sizes = dict(n_steps=args.n_steps, hop=args.hop, n_hidden=args.hidden, n_layers=args.layers,
                 max_epochs=args.max_epochs, patience=args.patience, seed=args.seed, batch_size=args.batch_size)
    if args.lazy_windows:  # the same run, cut batch by batch from memory-mapped files (training/lazy.py)
        path, ckpt = train_lazy(corpus, args.family, args.setup, span_k=args.span_k, lookahead=args.lookahead, **sizes)
    elif args.family == "causal":
        path, ckpt = train_causal(corpus, args.setup, lookahead=CI.lookahead if args.lookahead is None else args.lookahead, **sizes)
    elif args.lookahead is not None:
        raise HeadposeError(None, f"--lookahead is for the causal family; a {args.family} model reads the whole utterance")
    elif args.family == "sequence_cvae":
        path, ckpt = train_sequence_cvae(corpus, args.setup, span_k=args.span_k, **sizes)
    elif args.family == "speech_prior":
        path, ckpt = train_speech_prior(corpus, args.setup, span_k=args.span_k, **sizes)
    else:
        path, ckpt = train_family(corpus, args.family, args.setup, span_k=args.span_k, **sizes)
    h = ckpt["history"]
    if lead:
        print(f"{args.family} {args.setup}: {len(h)} epochs, best validation loss {min(r['val_loss'] for r in h):.4g}; "
              f"checkpoint {from_here(path)} ({time.perf_counter() - t0:.0f} s)")


def _models(args) -> None:
    """headpose models"""
    from headpose_lib.core.paths import corpus_dir
    from headpose_lib.training.cache import list_checkpoints
    rows = list_checkpoints(corpus_dir(args.corpus))
    if not rows:
        print(f"no trained models under {from_here(corpus_dir(args.corpus))}: run `make notebooks` or `headpose train`")
    for r in rows:
        print(f"{r['family']:<13} {r['setup']:<12} {r['role']:<9} epochs {r['epochs']:>3}  val {r['val_loss']:.4g}  {from_here(r['path'])}")


def build_parser() -> argparse.ArgumentParser:
    """The argument parser for all subcommands."""
    ap = argparse.ArgumentParser(prog="headpose", description="Predicting head pose in dyadic conversation.")
    ap.add_argument("--debug", action="store_true", help="show tracebacks instead of one-line errors")
    sub = ap.add_subparsers(dest="command", required=True)
    corpus = sub.add_parser("corpus", help="make, prepare and check corpora").add_subparsers(dest="action", required=True)
    g = corpus.add_parser("generate", help="generate the synthetic two-actor dyadic corpus")
    g.add_argument("--profile", default="quick", help="quick (CI size, about 30 minutes of speech) or paper (3600 utterances)")
    g.add_argument("--seed", type=int, default=0, help="every random choice flows from this seed")
    g.add_argument("--out", type=from_cwd, required=True, help="corpus folder to write")
    g.add_argument("--overwrite", action="store_true", help="replace a corpus already in --out")
    g.add_argument("--nod-lead", type=float, metavar="SECONDS",
                   help="how long before its accent's F0 peak a speaker's nod peaks (default 0.05; negative: after)")
    g.set_defaults(func=_generate)
    p = corpus.add_parser("prepare", help="recover rigid rotation, remove failed reconstructions, normalise")
    p.add_argument("dir", type=from_cwd, help="corpus folder")
    p.add_argument("--z-threshold", type=float, default=15.0, help="robust z-score above which a track is an outlier")
    p.add_argument("--force", action="store_true", help="prepare again even if derived/prepared is current")
    p.add_argument("--centre", choices=("none", "session"), default="none",
                   help="session: each session's pose of each actor relative to its median pose (where the camera "
                        "stood), recorded in derived/prepared/centre.json; none (default): as recorded")
    p.set_defaults(func=_prepare)
    from headpose_lib.corpus.check import add_check_parser
    from headpose_lib.corpus.importers import add_import_parser
    add_import_parser(corpus)
    add_check_parser(corpus)
    from headpose_lib.synthetic.studio import add_record_parser
    add_record_parser(corpus)

    pr = sub.add_parser("predict", help="head rotation at 59.94 fps from a speech recording")
    pr.add_argument("speech", type=Path, help="speech recording (WAV, FLAC or anything libsndfile reads; any rate)")
    pr.add_argument("--model", help="checkpoint (best.pt) from `headpose train` or the notebooks, or a shipped model: "
                                     "paper:<setup> (BLSTM) or paper:<family>/<setup>; by default the role's combined "
                                     "BLSTM, or with --samples our CVAE with its speech prior (the paper's: paper:cvae/<setup>)")
    pr.add_argument("--role", choices=("speaker", "listener"), required=True,
                    help="the head of the person speaking, or of a listener responding to the speech")
    pr.add_argument("--out", type=Path, required=True, help="output file: .csv, .npz or .bvh (chosen by the ending)")
    pr.add_argument("--samples", type=int, default=1, help="number of CVAE samples (CVAE checkpoints only; above 1 "
                                                            "without --model: paper:speech_prior/<role>_AB)")
    pr.add_argument("--seed", type=int, default=0, help="seeds the CVAE's draws of z: the same seed, the same output")
    pr.add_argument("--channel", default="mean", help="'mean' of all channels, or a channel number (0 is the first)")
    pr.add_argument("--prior", type=Path, help="earlier motion (.csv or .npz in degrees) to start the prior-motion "
                                                "model from; without it, it starts from rest")
    pr.add_argument("--lookahead", type=int, help="causal models: frames of audio read past each head frame "
                                                   "(picks paper:causal/<setup>'s model; a checkpoint must match)")
    pr.add_argument("--amplitude", type=float, default=1.0, metavar="K",
                    help="scale each sample's motion about its own mean by K > 0 (1, the default: as predicted)")
    pr.add_argument("--relative", action="store_true",
                    help="output relative to rest: the mean pose of the model's training data subtracted")
    pr.add_argument("--recentre", type=Path, metavar="TRACK",
                    help="move the prediction's mean to the mean of this head track of the person in your camera "
                         "(.csv time,x,y,z degrees at any rate, OpenFace or time,rx,ry,rz; or a predict .npz)")
    pr.add_argument("--quiet", action="store_true", help="no progress bar")
    pr.set_defaults(func=_predict)

    tr = sub.add_parser("train", help="train a model on the corpus of HEADPOSE_CORPUS with the paper's protocol")
    tr.add_argument("family", choices=("blstm", "prior_motion", "cvae", "sequence_cvae", "speech_prior", "causal"),
                    help="which model (sections 4.1, 4.2, 4.3; sequence_cvae: our CVAE, notebook 09; speech_prior: "
                         "it with the prior that hears the speech, fitted after it; causal: our live model, notebook 10)")
    tr.add_argument("setup", help="speaker_A, speaker_B, listener_A, listener_B, speaker_AB or listener_AB")
    tr.add_argument("--corpus", type=from_cwd, help="corpus folder (default: HEADPOSE_CORPUS, else data/synthetic)")
    tr.add_argument("--n-steps", type=int, help=f"window length n, 29..129 (default {CI.n_steps}; paper: 129)")
    tr.add_argument("--span-k", type=int,
                    help=f"frames predicted per step, BLSTM and CVAE (default {CI.span_k}; paper: 9)")
    tr.add_argument("--hop", type=int,
                    help=f"stride between training windows (default {CI.train_hop}, sequence_cvae and speech_prior "
                         f"{CI.sequence_hop}, causal {CI.causal_hop}: the notebooks'; with --init, the model's)")
    tr.add_argument("--hidden", type=int, help=f"LSTM units per direction and layer (default {CI.n_hidden})")
    tr.add_argument("--layers", type=int, help=f"stacked BLSTM layers (default {CI.n_layers})")
    tr.add_argument("--max-epochs", type=int, default=None, help="cap on epochs (default: run the protocol to its end)")
    tr.add_argument("--patience", type=int, default=5, help="epochs without improvement before the lr drops")
    tr.add_argument("--batch-size", type=int,
                    help=f"windows per batch (default {CI.batch_size}; with --init, the model's)")
    tr.add_argument("--seed", type=int, default=0, help="seeds the initial weights and the shuffling")
    tr.add_argument("--lookahead", type=int, help="causal family: frames of audio read past each head frame (default 6)")
    tr.add_argument("--init", metavar="MODEL",
                    help="fine-tune from a trained model of the same family (blstm, prior_motion, cvae, causal): a "
                         "checkpoint, a run folder of the cache, or a shipped paper:<setup> / paper:<family>/<setup>; "
                         "its architecture and window are kept (--n-steps, --span-k, --hidden, --layers, --lookahead "
                         "may only repeat them), the corpus's own normalisation is used")
    tr.add_argument("--device", help="cpu, cuda or cuda:N (default: cuda if present, else cpu); under torchrun, "
                                     "cuda puts rank r on cuda:r")
    tr.add_argument("--lazy-windows", action="store_true",
                    help="cut each batch's windows from memory-mapped features and poses (a corpus larger than "
                         "memory); the same run and weights as without")
    tr.set_defaults(func=_train)

    from headpose_lib.app.paper import add_paper_parser
    add_paper_parser(sub)

    mo = sub.add_parser("models", help="list the trained checkpoints of a corpus")
    mo.add_argument("--corpus", type=from_cwd, help="corpus folder (default: HEADPOSE_CORPUS, else data/synthetic)")
    mo.set_defaults(func=_models)
    from headpose_lib.app.render import add_render_parser
    add_render_parser(sub)
    from headpose_lib.app.live import add_live_parser
    add_live_parser(sub)
    from headpose_lib.app.score import add_score_parser
    add_score_parser(sub)
    return ap


def main(argv: list[str] | None = None) -> int:
    """Entry point: run a subcommand; bad input gives a one-line message and exit status 2."""
    args = build_parser().parse_args(argv)
    try:
        args.func(args)
    except HeadposeError as exc:
        if args.debug:
            raise
        where = f"{from_here(exc.path)}: " if exc.path else ""  # the file as the user would name it
        print(f"headpose: error: {where}{exc.problem}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("headpose: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # the reader stopped early (`headpose corpus check DIR | head`): not an error of ours
        with contextlib.suppress(OSError, ValueError, AttributeError):  # the interpreter's last flush goes nowhere
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    return 0


if __name__ == "__main__":
    sys.exit(main())
