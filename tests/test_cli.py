"""The headpose command: subcommands, one-line errors and exit codes."""

import subprocess
import sys

import numpy as np

from headpose_lib.cli import main


def test_generate_and_prepare(tmp_path, capsys):
    out = tmp_path / "c"
    assert main(["corpus", "generate", "--profile", "tiny", "--seed", "1", "--out", str(out)]) == 0
    assert (out / "corpus.json").is_file()
    assert main(["corpus", "prepare", str(out)]) == 0
    assert "prepared" in capsys.readouterr().out


def test_errors_are_one_line_with_exit_status_2(tmp_path):
    out = tmp_path / "c"
    main(["corpus", "generate", "--profile", "tiny", "--seed", "1", "--out", str(out)])
    lm = out / "sessions" / "s000" / "landmarks_A.npy"
    x = np.load(lm)
    x[0, 0, 0] = np.nan
    np.save(lm, x)
    r = subprocess.run([sys.executable, "-m", "headpose_lib.cli", "corpus", "prepare", str(out)],
                       capture_output=True, text=True)
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "landmarks_A.npy" in lines[0] and "Traceback" not in r.stderr


def test_generate_refuses_to_overwrite(tmp_path, capsys):
    out = tmp_path / "c"
    assert main(["corpus", "generate", "--profile", "tiny", "--out", str(out)]) == 0
    assert main(["corpus", "generate", "--profile", "tiny", "--out", str(out)]) == 2
    assert "already holds a corpus" in capsys.readouterr().err
    assert main(["corpus", "generate", "--profile", "nope", "--out", str(tmp_path / "d")]) == 2
