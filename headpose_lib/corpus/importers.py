"""`headpose corpus import`: one session of a real corpus from recordings, head pose only (no landmarks).

Head pose, one file per actor, with timestamps on the audio's clock (0 s = the first audio sample):

- OpenFace 2.0 (`pose_format="openface"`, FeatureExtraction's CSV; column names may start with spaces):
  `timestamp` (s), `success`, `confidence` and `pose_Rx`, `pose_Ry`, `pose_Rz` (radians). A frame is invalid
  when success is 0 or confidence is below `min_confidence` (default 0.8). OpenFace's rotation is
  R_of = Rx(pose_Rx) Ry(pose_Ry) Rz(pose_Rz), ordinary right-handed rotation matrices (OpenFace's
  Euler2RotationMatrix), in its camera frame: x right, y down, z forward (away from the camera), and R_of = I
  is a face looking straight into the camera. Headpose's frame (`headpose_lib.core.rotation`) is x right, y up,
  z towards the camera, with zero rotation the same frontal face. The two frames differ by a half turn
  about x, D = diag(1, -1, -1), so our rotation matrix is R = D R_of D = Rx(rx) Ry(-ry) Rz(-rz), which
  `rotation.matrix_to_euler` turns into our (nod x, yaw y, roll z) in degrees. For small angles that is
  nod = +pose_Rx, yaw = -pose_Ry, roll = -pose_Rz: looking down is +nod in both, turning to the camera's
  right is -Ry in OpenFace and +yaw here.
- plain CSV (`pose_format="csv"`): columns `time,x,y,z`, seconds and degrees already in headpose's
  convention (nod x: + tips the face down; yaw y: + turns the face towards the camera's right; roll z:
  + tilts the top of the head towards the camera's left). An empty or NaN angle marks an invalid frame.

Resampling: the track is converted to headpose angles at its own frame rate (the mean step of its
timestamps, gaps left out), then linearly interpolated at the frames k * 1001 / 60000 s. Invalid stretches
are masked, never invented: a frame is invalid when an interpolation neighbour (a source frame it draws on
with a non-zero weight) is invalid, when its two neighbours are more than `max_gap_frames` (2) source frame
steps apart (so one dropped frame is bridged, two are not; half a step of tolerance absorbs timestamp
rounding), or when it lies outside the track. Invalid frames hold 0 in pose_<actor>.npy and False in
valid_<actor>.npy. The session ends with the shortest of the two tracks and the two audio files.

Audio: one WAV/FLAC (anything soundfile reads) per actor, at any rate; one channel is picked (or the mean of
all) and written as 16 kHz mono PCM16 audio_<actor>.wav (`headpose_lib.corpus.audio`).

Utterances: a CSV `speaker,start_s,end_s` or an RTTM file (`SPEAKER <file> <chan> <start> <dur> <NA> <NA>
<name> ...`; other line types are skipped). Speaker names are mapped to actors by `speaker_names`
({name: "A" | "B"}; names that already are A or B need no mapping). Times become frames by rounding
(start inclusive, end exclusive), utterances are clipped to the session, and those under 1 s (59.94
frames, so fewer than 60) or entirely outside it are dropped and counted.

A new corpus is built in a temporary folder beside `out_dir` and renamed at the end; a session added to an
existing (imported) corpus is built in a temporary folder inside it, renamed into place, and corpus.json is
rewritten atomically last.
"""

from __future__ import annotations

import csv
import json
import math
import os
import re
import shutil
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from headpose_lib.core.atomic import save_npy, write_text
from headpose_lib.core.conventions import ACTORS, FPS, FRAME_TIME, SAMPLE_RATE, n_frames_for
from headpose_lib.core.errors import HeadposeError
from headpose_lib.core.rotation import euler_to_matrix, matrix_to_euler

MIN_UTTERANCE_FRAMES = math.ceil(FPS)  # 60 frames: the shortest utterance of at least 1 s
MIN_CONFIDENCE = 0.8
MAX_GAP_FRAMES = 2.0
POSE_FORMATS = ("openface", "csv")
OPENFACE_COLUMNS = ("timestamp", "success", "confidence", "pose_Rx", "pose_Ry", "pose_Rz")
SESSION_ID = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]*$")


@dataclass
class PoseTrack:
    """A head pose track at its own frame rate, in headpose's convention."""

    times: np.ndarray   # (N,) seconds, strictly increasing
    angles: np.ndarray  # (N, 3) degrees, nod x, yaw y, roll z; 0 where invalid
    valid: np.ndarray   # (N,) bool

    @property
    def step(self) -> float:
        """The source frame interval in seconds: the mean step, leaving out gaps (steps over 1.5 median steps)."""
        d = np.diff(self.times)  # (N - 1,) rounded timestamps (OpenFace writes ms) make single steps uneven
        return float(d[d < 1.5 * np.median(d)].mean())


@dataclass
class ImportReport:
    """What `import_session` wrote."""

    out_dir: Path
    session_id: str
    n_frames: int
    n_utterances: int
    n_short: int = 0        # utterances under 1 s, dropped
    n_outside: int = 0      # utterances entirely outside the session, dropped
    n_clipped: int = 0      # utterances cut at the session's start or end
    source_fps: dict = field(default_factory=dict)      # actor -> frame rate of the pose file
    invalid_frames: dict = field(default_factory=dict)  # actor -> invalid frames after resampling

    def lines(self) -> list[str]:
        """A short human-readable summary."""
        out = [(f"imported session {self.session_id} into {self.out_dir}: {self.n_frames} frames "
                f"({self.n_frames * FRAME_TIME:.1f} s), {self.n_utterances} utterances")]
        out.append(f"dropped {self.n_short} utterance(s) under 1 s and {self.n_outside} outside the session; "
                   f"clipped {self.n_clipped}")
        for a in ACTORS:
            out.append(f"actor {a}: pose at {self.source_fps[a]:.2f} fps, {self.invalid_frames[a]} invalid frames "
                       f"({100 * self.invalid_frames[a] / max(self.n_frames, 1):.1f} %)")
        return out


def openface_to_headpose(rx: np.ndarray, ry: np.ndarray, rz: np.ndarray) -> np.ndarray:
    """OpenFace pose_Rx, pose_Ry, pose_Rz (radians, camera frame x right, y down, z forward) as our angles (N, 3) degrees."""
    a, o = np.rad2deg(np.stack([rx, ry, rz], -1)), np.zeros_like(rx)  # (N, 3) degrees
    one_axis = [euler_to_matrix(np.stack([a[:, 0], o, o], -1)), euler_to_matrix(np.stack([o, a[:, 1], o], -1)),
                euler_to_matrix(np.stack([o, o, a[:, 2]], -1))]  # Rx, Ry, Rz, each (N, 3, 3)
    r_of = one_axis[0] @ one_axis[1] @ one_axis[2]  # (N, 3, 3) OpenFace: R = Rx Ry Rz
    d = np.diag([1.0, -1.0, -1.0])      # half turn about x: OpenFace's camera frame -> ours
    return matrix_to_euler(d @ r_of @ d)  # (N, 3)


def _numbers(path: Path, header: list[str], rows: list[list[str]], names: tuple, first_line: int = 2) -> np.ndarray:
    """The named columns of CSV rows as float64 (N, len(names)); empty cells are NaN."""
    index = {c.strip(): i for i, c in enumerate(header)}
    missing = [c for c in names if c not in index]
    if missing:
        raise HeadposeError(path, f"missing column(s) {', '.join(missing)}")
    cols = [index[c] for c in names]
    out = np.empty((len(rows), len(names)))  # (N, columns)
    for n, row in enumerate(rows):
        try:
            out[n] = [float(row[i]) if row[i].strip() else np.nan for i in cols]
        except (IndexError, ValueError):
            raise HeadposeError(path, f"line {n + first_line}: expected numbers in columns {', '.join(names)}") from None
    return out


def _read_rows(path: Path) -> tuple[list[str], list[list[str]]]:
    """Header and non-empty rows of a CSV file."""
    path = Path(path)
    if not path.is_file():
        raise HeadposeError(path, "file is missing")
    with path.open(newline="") as f:
        rows = [r for r in csv.reader(f) if r and any(c.strip() for c in r)]
    if len(rows) < 3:
        raise HeadposeError(path, f"{max(len(rows) - 1, 0)} data rows, a pose track needs at least 2")
    return rows[0], rows[1:]


def _checked_times(path: Path, times: np.ndarray) -> np.ndarray:
    """Timestamps (N,) that are finite and strictly increasing."""
    bad = ~np.isfinite(times)
    if bad.any():
        raise HeadposeError(path, f"line {int(np.argmax(bad)) + 2}: timestamp is not a number")
    back = np.diff(times) <= 0
    if back.any():
        raise HeadposeError(path, f"line {int(np.argmax(back)) + 3}: timestamps must increase")
    return times


def read_openface(path: str | os.PathLike, min_confidence: float = MIN_CONFIDENCE) -> PoseTrack:
    """An OpenFace 2.0 CSV as a PoseTrack in headpose's convention (see the module docstring)."""
    path = Path(path)
    header, rows = _read_rows(path)
    names = [c.strip() for c in header]
    if "face_id" in names:
        faces = {r[names.index("face_id")].strip() for r in rows if len(r) > names.index("face_id")}
        if len(faces) > 1:
            raise HeadposeError(path, f"holds {len(faces)} faces (face_id {', '.join(sorted(faces))}): give one face per file")
    x = _numbers(path, header, rows, OPENFACE_COLUMNS)  # (N, 6)
    times = _checked_times(path, x[:, 0])
    valid = (x[:, 1] == 1) & (x[:, 2] >= min_confidence) & np.isfinite(x[:, 3:]).all(axis=1)
    rad = np.where(valid[:, None], x[:, 3:], 0.0)  # (N, 3)
    angles = np.where(valid[:, None], openface_to_headpose(rad[:, 0], rad[:, 1], rad[:, 2]), 0.0)  # (N, 3)
    return PoseTrack(times, angles, valid)


def read_pose_csv(path: str | os.PathLike) -> PoseTrack:
    """A plain CSV time,x,y,z (seconds, degrees in headpose's convention) as a PoseTrack."""
    path = Path(path)
    header, rows = _read_rows(path)
    x = _numbers(path, header, rows, ("time", "x", "y", "z"))  # (N, 4)
    times = _checked_times(path, x[:, 0])
    valid = np.isfinite(x[:, 1:]).all(axis=1)
    return PoseTrack(times, np.where(valid[:, None], x[:, 1:], 0.0), valid)


def read_pose(path: str | os.PathLike, pose_format: str, min_confidence: float = MIN_CONFIDENCE) -> PoseTrack:
    """A pose file in one of POSE_FORMATS."""
    if pose_format == "openface":
        return read_openface(path, min_confidence)
    if pose_format == "csv":
        return read_pose_csv(path)
    raise HeadposeError(path, f"unknown pose format {pose_format!r}: choose from {', '.join(POSE_FORMATS)}")


def pose_frames(track: PoseTrack) -> int:
    """Motion frames k with k * 1001 / 60000 s no later than the track's last timestamp."""
    return math.floor(float(track.times[-1]) / FRAME_TIME + 1e-9) + 1


def resample_pose(track: PoseTrack, n_frames: int, max_gap_frames: float = MAX_GAP_FRAMES) -> tuple[np.ndarray, np.ndarray]:
    """Linear interpolation onto frames 0..n_frames-1 at 60000/1001 fps: (pose (n_frames, 3), valid (n_frames,))."""
    ts, n = track.times, len(track.times)
    t = np.arange(n_frames) * FRAME_TIME  # (n_frames,)
    i = np.clip(np.searchsorted(ts, t, side="right") - 1, 0, n - 2)  # (n_frames,) left neighbour
    gap = ts[i + 1] - ts[i]
    w = np.clip((t - ts[i]) / gap, 0.0, 1.0)  # (n_frames,) weight of the right neighbour
    eps = 1e-6 * track.step
    inside = (t >= ts[0] - eps) & (t <= ts[-1] + eps)
    uses_left, uses_right = w < 1.0, w > 0.0
    gap_ok = (gap <= (max_gap_frames + 0.5) * track.step) | ~(uses_left & uses_right)  # half a step of jitter
    valid = inside & gap_ok & (track.valid[i] | ~uses_left) & (track.valid[i + 1] | ~uses_right)
    pose = (1.0 - w)[:, None] * track.angles[i] + w[:, None] * track.angles[i + 1]  # (n_frames, 3)
    return np.where(valid[:, None], pose, 0.0).astype(np.float32), valid


@dataclass(frozen=True)
class Turn:
    """One utterance in seconds, from a turns file."""

    speaker: str  # actor A or B
    start_s: float
    end_s: float
    line: int


def _actor(path: Path, line: int, name: str, speaker_names: dict | None) -> str:
    """The actor (A or B) of a speaker name."""
    mapping = speaker_names if speaker_names else {a: a for a in ACTORS}
    if name not in mapping:
        raise HeadposeError(path, f"line {line}: speaker {name!r} is not mapped to an actor "
                                  f"(map it with speaker_names={{{name!r}: 'A'}} or --speaker {name}=A)")
    actor = mapping[name]
    if actor not in ACTORS:
        raise HeadposeError(path, f"line {line}: speaker {name!r} is mapped to {actor!r}, not A or B")
    return actor


def read_turns(path: str | os.PathLike, speaker_names: dict | None = None) -> list[Turn]:
    """Utterances of a CSV (speaker,start_s,end_s) or an RTTM file, with speakers mapped to actors."""
    path = Path(path)
    if not path.is_file():
        raise HeadposeError(path, "file is missing")
    turns = []
    if path.suffix.lower() == ".rttm":
        for line, text in enumerate(path.read_text().splitlines(), start=1):
            f = text.split()
            if not f or f[0].startswith("#") or f[0] != "SPEAKER":
                continue
            if len(f) < 8:
                raise HeadposeError(path, f"line {line}: an RTTM SPEAKER line needs at least 8 fields, got {len(f)}")
            try:
                start, dur = float(f[3]), float(f[4])
            except ValueError:
                raise HeadposeError(path, f"line {line}: onset {f[3]!r} and duration {f[4]!r} must be numbers") from None
            if not (math.isfinite(start) and math.isfinite(dur)) or dur <= 0:
                raise HeadposeError(path, f"line {line}: duration {f[4]} must be a positive number")
            turns.append(Turn(_actor(path, line, f[7], speaker_names), start, start + dur, line))
    elif path.suffix.lower() == ".csv":
        with path.open(newline="") as fh:
            reader = csv.DictReader(fh)
            columns = [c.strip() for c in reader.fieldnames or ()]
            missing = [c for c in ("speaker", "start_s", "end_s") if c not in columns]
            if missing:
                raise HeadposeError(path, f"missing column(s) {', '.join(missing)} (columns: {', '.join(columns) or 'none'})")
            reader.fieldnames = columns
            for line, row in enumerate(reader, start=2):
                try:
                    start, end = float(row["start_s"]), float(row["end_s"])
                except (TypeError, ValueError):
                    raise HeadposeError(path, f"line {line}: start_s and end_s must be numbers") from None
                if not (math.isfinite(start) and math.isfinite(end)) or start >= end:
                    raise HeadposeError(path, f"line {line}: start_s {row['start_s']} must be before end_s {row['end_s']}")
                turns.append(Turn(_actor(path, line, (row["speaker"] or "").strip(), speaker_names), start, end, line))
    else:
        raise HeadposeError(path, f"unknown utterance file type {path.suffix or '(no ending)'!r}: use .csv or .rttm")
    if not turns:
        raise HeadposeError(path, "no utterances")
    return turns


def turns_to_utterances(turns: list[Turn], session_id: str, n_frames: int):
    """Utterances in frames, clipped to the session, under 1 s dropped: (utterances, n_short, n_outside, n_clipped)."""
    from headpose_lib.corpus.load import Utterance
    spans, n_short, n_outside, n_clipped = [], 0, 0, 0
    for turn in turns:
        start, end = round(turn.start_s * FPS), round(turn.end_s * FPS)
        if end <= 0 or start >= n_frames:
            n_outside += 1
            continue
        if start < 0 or end > n_frames:
            start, end = max(start, 0), min(end, n_frames)
            n_clipped += 1
        if end - start < MIN_UTTERANCE_FRAMES:
            n_short += 1
            continue
        spans.append((start, end, turn.speaker))
    spans.sort()
    utts = [Utterance(f"{session_id}_u{k:03d}", session_id, spk, s, e) for k, (s, e, spk) in enumerate(spans)]
    return utts, n_short, n_outside, n_clipped


def _channel(channel, actor: str):
    """The audio channel option of one actor ("mean", an index, or a dict by actor)."""
    return channel.get(actor, "mean") if isinstance(channel, dict) else channel


def _new_folder(parent: Path, prefix: str) -> Path:
    """A fresh temporary folder in `parent` with the usual permissions."""
    tmp = Path(tempfile.mkdtemp(prefix=prefix, dir=parent))
    umask = os.umask(0)
    os.umask(umask)
    tmp.chmod(0o777 & ~umask)  # mkdtemp makes 0700
    return tmp


def _existing_meta(out: Path, session_id: str, overwrite: bool) -> dict | None:
    """corpus.json of the corpus in `out` to add the session to, or None when `out` is to be a new corpus."""
    if not (out / "corpus.json").is_file():
        if out.exists() and (not out.is_dir() or any(out.iterdir())):
            raise HeadposeError(out, "exists and is not a corpus folder: give a new or empty folder, or an imported corpus")
        if not out.parent.is_dir():
            raise HeadposeError(out, f"folder {out.parent} does not exist")
        return None
    from headpose_lib.corpus.load import load_corpus
    meta = load_corpus(out).meta
    if meta.get("synthetic"):
        raise HeadposeError(out / "corpus.json", "is a synthetic corpus: import real sessions into a corpus of their own")
    taken = any(s.get("id") == session_id for s in meta["sessions"]) or (out / "sessions" / session_id).exists()
    if taken and not overwrite:
        raise HeadposeError(out / "sessions" / session_id, "session already exists (pass overwrite=True or --overwrite)")
    return meta


def import_session(out_dir: str | os.PathLike, session_id: str, pose: dict, audio: dict, utterances: str | os.PathLike,
                   pose_format: str = "openface", speaker_names: dict | None = None,
                   min_confidence: float = MIN_CONFIDENCE, audio_channel: int | str | dict = "mean",
                   max_gap_frames: float = MAX_GAP_FRAMES, name: str | None = None,
                   overwrite: bool = False) -> ImportReport:
    """Import one conversation (pose and audio files by actor, a turns file) as a session of the corpus in out_dir."""
    from headpose_lib.corpus.audio import load_audio, write_wav
    from headpose_lib.corpus.load import FORMAT, N_LANDMARKS, VERSION, write_utterances

    out = Path(out_dir)
    if not SESSION_ID.match(session_id):
        raise HeadposeError(None, f"session id {session_id!r} must be letters, digits, '_', '-' or '.'")
    for what, files in (("pose", pose), ("audio", audio)):
        if set(files) != set(ACTORS):
            raise HeadposeError(None, f"{what} needs one file for each actor A and B, got {sorted(files)}")
    meta = _existing_meta(out, session_id, overwrite)
    tracks = {a: read_pose(pose[a], pose_format, min_confidence) for a in ACTORS}
    sound = {a: load_audio(audio[a], channel=_channel(audio_channel, a)) for a in ACTORS}  # (n_samples,) 16 kHz
    n_frames = min([pose_frames(tracks[a]) for a in ACTORS] + [n_frames_for(len(sound[a])) for a in ACTORS])
    if n_frames < MIN_UTTERANCE_FRAMES:
        raise HeadposeError(None, f"session {session_id} would be {n_frames} frames long: the pose and audio files "
                                  "must overlap for at least 1 s")
    resampled = {a: resample_pose(tracks[a], n_frames, max_gap_frames) for a in ACTORS}
    utts, n_short, n_outside, n_clipped = turns_to_utterances(read_turns(utterances, speaker_names), session_id, n_frames)
    if not utts:
        raise HeadposeError(utterances, f"no utterance of at least 1 s lies within the session's {n_frames} frames")

    def write_session(folder: Path) -> None:
        """The session's files into `folder`."""
        folder.mkdir(parents=True, exist_ok=True)
        for a in ACTORS:
            save_npy(folder / f"pose_{a}.npy", resampled[a][0])   # (n_frames, 3) float32, 0 where invalid
            save_npy(folder / f"valid_{a}.npy", resampled[a][1])  # (n_frames,) bool
            write_wav(folder / f"audio_{a}.wav", sound[a])
        write_utterances(folder / "utterances.csv", utts)

    source = {"pose_format": pose_format, "min_confidence": min_confidence,
              **{f"pose_{a}": Path(pose[a]).name for a in ACTORS}, **{f"audio_{a}": Path(audio[a]).name for a in ACTORS},
              "utterances": Path(utterances).name}
    entry = {"id": session_id, "n_frames": n_frames, "source": source}
    if meta is None:  # a new corpus: build all of it beside out_dir, then rename
        tmp = _new_folder(out.parent, f".{out.name}.import-")
        try:
            write_session(tmp / "sessions" / session_id)
            meta = {"format": FORMAT, "version": VERSION, "name": name or out.name, "fps": [60000, 1001],
                    "sample_rate": SAMPLE_RATE, "n_landmarks": N_LANDMARKS, "actors": {a: {} for a in ACTORS},
                    "sessions": [entry], "synthetic": False}
            write_text(tmp / "corpus.json", json.dumps(meta, indent=1) + "\n")
            if out.is_dir():
                out.rmdir()  # empty, checked above
            tmp.rename(out)
        finally:
            shutil.rmtree(tmp, ignore_errors=True)
    else:  # a session added to an imported corpus: build it inside, rename it into place, then corpus.json
        (out / "sessions").mkdir(exist_ok=True)
        tmp = _new_folder(out / "sessions", f".{session_id}.import-")
        old = None
        try:
            write_session(tmp)
            target = out / "sessions" / session_id
            if target.exists():
                old = _new_folder(out / "sessions", f".{session_id}.old-")
                target.rename(old / session_id)
            tmp.rename(target)
            meta["sessions"] = [s for s in meta["sessions"] if s.get("id") != session_id] + [entry]
            if name:
                meta["name"] = name
            write_text(out / "corpus.json", json.dumps(meta, indent=1) + "\n")
        finally:
            shutil.rmtree(tmp, ignore_errors=True)
            if old is not None:
                shutil.rmtree(old, ignore_errors=True)
    return ImportReport(out.resolve(), session_id, n_frames, len(utts), n_short, n_outside, n_clipped,
                        source_fps={a: 1.0 / tracks[a].step for a in ACTORS},
                        invalid_frames={a: int((~resampled[a][1]).sum()) for a in ACTORS})


def _speaker_pair(text: str) -> tuple[str, str]:
    """NAME=A from the command line."""
    name, sep, actor = text.rpartition("=")
    if not sep or not name or actor not in ACTORS:
        raise ValueError(text)
    return name, actor


def _channel_arg(text: str):
    """'mean' or a channel index from the command line."""
    return text if text == "mean" else int(text)


def _run_import(args) -> None:
    """headpose corpus import"""
    report = import_session(
        args.out, args.session, pose={"A": args.pose_a, "B": args.pose_b}, audio={"A": args.audio_a, "B": args.audio_b},
        utterances=args.utterances, pose_format=args.pose_format, speaker_names=dict(args.speaker) or None,
        min_confidence=args.min_confidence, audio_channel={"A": args.channel_a, "B": args.channel_b},
        max_gap_frames=args.max_gap_frames, name=args.name, overwrite=args.overwrite)
    print("\n".join(report.lines()))


def add_import_parser(corpus_subparsers) -> None:
    """Register `headpose corpus import` on the `headpose corpus` subparsers."""
    p = corpus_subparsers.add_parser(
        "import", help="add one recorded conversation (head pose, audio, turns) as a session of a real corpus",
        description="Build a corpus session from real recordings: head pose per actor (OpenFace 2.0 CSV or "
                    "time,x,y,z degrees), one audio file per actor and the utterance turns (CSV or RTTM). Run it "
                    "once per conversation with the same --out to build a corpus of several sessions.")
    p.add_argument("--out", type=Path, required=True, help="corpus folder: new or empty, or an imported corpus to add to")
    p.add_argument("--session", required=True, help="session id, e.g. s000 (letters, digits, '_', '-', '.')")
    p.add_argument("--pose-a", type=Path, required=True, help="head pose file of actor A")
    p.add_argument("--pose-b", type=Path, required=True, help="head pose file of actor B")
    p.add_argument("--pose-format", choices=POSE_FORMATS, default="openface",
                   help="openface: OpenFace 2.0 CSV (pose_R* radians, camera frame); csv: time,x,y,z degrees in "
                        "headpose's convention (default: openface)")
    p.add_argument("--audio-a", type=Path, required=True, help="audio of actor A (WAV, FLAC, any rate)")
    p.add_argument("--audio-b", type=Path, required=True, help="audio of actor B (WAV, FLAC, any rate)")
    p.add_argument("--channel-a", type=_channel_arg, default="mean",
                   help="channel of actor A's audio file: an index from 0, or 'mean' to mix all (default)")
    p.add_argument("--channel-b", type=_channel_arg, default="mean",
                   help="channel of actor B's audio file: an index from 0, or 'mean' to mix all (default)")
    p.add_argument("--utterances", type=Path, required=True,
                   help="turns: .csv with speaker,start_s,end_s or .rttm (SPEAKER lines)")
    p.add_argument("--speaker", type=_speaker_pair, action="append", default=[], metavar="NAME=ACTOR",
                   help="map a speaker name of the turns file to actor A or B (repeat; names A and B need none)")
    p.add_argument("--min-confidence", type=float, default=MIN_CONFIDENCE,
                   help=f"OpenFace frames below this confidence are invalid (default {MIN_CONFIDENCE})")
    p.add_argument("--max-gap-frames", type=float, default=MAX_GAP_FRAMES,
                   help=f"no interpolation across timestamps further apart than this many source frames "
                        f"(default {MAX_GAP_FRAMES:g})")
    p.add_argument("--name", help="corpus name in corpus.json (default: the folder's name)")
    p.add_argument("--overwrite", action="store_true", help="replace a session of the same id")
    p.set_defaults(func=_run_import)
