"""rgs-batch under hostile input (issue 25): survey ids that could name --out or collide,
frames and survey folders that are links out of the archive, bad manifests. Through the
`rgs-batch` entry point, compared with the `rgs` binary where both read the same entries."""

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pyarrow.parquet as pq
import pytest

import rgs
from conftest import PROFILE, demo_frames, records, rgs_run

RGS_BATCH = Path(sys.executable).parent / "rgs-batch"


def rgs_batch(args, check=True):
    if not RGS_BATCH.exists():
        pytest.fail(f"the rgs-batch entry point is not installed at {RGS_BATCH} (cargo xtask setup)")
    r = subprocess.run([str(RGS_BATCH)] + [str(a) for a in args], capture_output=True, text=True)
    if check:
        assert r.returncode == 0, r.stdout + r.stderr
    return r


def passwd_marks() -> list[str]:
    """What no record may show of /etc/passwd: its first line and its first 8 bytes in hex."""
    data = open("/etc/passwd", "rb").read()
    return [data.splitlines()[0].decode(), " ".join(f"{b:02x}" for b in data[:8])]


def tree(root: Path) -> dict[str, tuple[int, int]]:
    """Every file under root: (inode, mtime_ns), to tell untouched from rewritten."""
    out = {}
    for p in sorted(root.rglob("*")):
        if p.is_file():
            st = p.stat()
            out[str(p.relative_to(root))] = (st.st_ino, st.st_mtime_ns)
    return out


IDS = [".", "..", "a/b", "a_b", "a b", "x" * 300]


def test_hostile_survey_ids_each_get_their_own_folder_and_nothing_else_is_touched(tmp_path):
    frames = demo_frames(tmp_path / "frames", 2 * len(IDS), 11)
    jpgs = sorted(frames.glob("*.jpg"))
    parent = tmp_path / "parent"
    out = parent / "out"
    (out / "surveys").mkdir(parents=True)
    keep = {
        parent / "operator.txt": "the operator's notes beside --out",
        parent / "surveys" / "kept.txt": "a surveys/ folder beside --out",
        out / "notes.txt": "the operator's notes in --out",
        out / "surveys" / "kept.txt": "a file of the operator's in --out/surveys",
        # a folder an earlier, killed run left: not this run's to delete
        out / "surveys" / ".partial-a_b-0123abcd" / "decisions.jsonl": "left by a killed run",
    }
    for p, text in keep.items():
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(text)
    man = tmp_path / "manifest.csv"
    rows = ["uri,survey"]
    mine = {}
    for i, sid in enumerate(IDS):
        mine[sid] = [str(f) for f in jpgs[2 * i : 2 * i + 2]]
        q = '"' + sid.replace('"', '""') + '"'
        rows += [f"{f},{q}" for f in mine[sid]]
    man.write_text("\n".join(rows) + "\n")

    def check_all():
        for p, text in keep.items():
            assert p.read_text() == text, p
        folders = {}
        for sid in IDS:
            d = out / "surveys" / rgs.survey_folder(sid)
            assert d.parent == out / "surveys" and d.is_dir(), sid
            fig = json.loads((d / "figures.json").read_text())
            assert fig["survey"] == sid and fig["log"] == str(d / "decisions.jsonl")
            srcs = [f["source"] for r in records(d / "decisions.jsonl") for f in r["frames"]]
            assert sorted(srcs) == mine[sid], f"survey {sid!r} has its own frames, in its own log"
            t = pq.read_table(d / "records.parquet")
            assert set(t.column("survey").to_pylist()) == {sid}
            folders[sid] = d.name
        assert len(set(folders.values())) == len(IDS)
        assert len(folders["x" * 300].encode()) <= 160
        summary = json.loads((out / "summary.json").read_text())
        assert sorted(s["survey"] for s in summary["surveys"]) == sorted(IDS)
        assert set(pq.read_table(out / "records.parquet").column("survey").to_pylist()) == set(IDS)
        left = sorted(p.name for p in (out / "surveys").iterdir() if p.name.startswith("."))
        assert left == [".partial-a_b-0123abcd"], left

    rgs_batch([PROFILE, man, "--out", out, "--num-cpus", "2"])
    check_all()

    # One survey left incomplete (as a job killed before its figures were written leaves
    # it): a re-run redoes exactly that one and leaves the complete ones as they are.
    incomplete = out / "surveys" / rgs.survey_folder("a_b")
    (incomplete / "figures.json").unlink()
    before = tree(out / "surveys")
    r = rgs_batch([PROFILE, man, "--out", out, "--num-cpus", "2"])
    assert f"{len(IDS) - 1} survey(s) already complete" in r.stderr, r.stderr
    assert f"2 frames in 1 survey(s)" in r.stderr, r.stderr
    after = tree(out / "surveys")
    for k, v in before.items():
        if not k.startswith(incomplete.name + "/"):
            assert after.get(k) == v, f"{k} was rewritten"
    check_all()

    # --force re-does them all, each replaced only once its new folder is complete.
    r = rgs_batch([PROFILE, man, "--out", out, "--num-cpus", "2", "--force"])
    assert f"{2 * len(IDS)} frames in {len(IDS)} survey(s)" in r.stderr, r.stderr
    check_all()


def test_links_out_of_the_archive_are_refused_as_rgs_run_refuses_them(tmp_path, rgs_bin):
    archive = tmp_path / "archive"
    hostile = demo_frames(archive / "hostile", 4, 12)
    outside = demo_frames(tmp_path / "elsewhere", 3, 13)
    os.symlink("/etc/passwd", hostile / "zz-passwd.jpg")  # (a) a link to a system file
    os.symlink(sorted(outside.glob("*.jpg"))[0], hostile / "zz-outside.jpg")  # (b) to a real frame outside
    os.symlink(outside, archive / "linked")  # (c) a survey folder that is a link out
    run_log = rgs_run(rgs_bin, hostile, tmp_path / "run")
    run_recs = records(run_log)
    cause = {r["frames"][0]["source"]: r.get("fail_safe_cause") for r in run_recs}
    link_why = ": refused: a symbolic link (not followed; frames must be regular files)"
    for name in ("zz-passwd.jpg", "zz-outside.jpg"):
        assert cause[str(hostile / name)] == f"camera down: frame {hostile / name}{link_why}", cause

    # The archive as a folder of survey folders.
    out = tmp_path / "out"
    rgs_batch([PROFILE, archive, "--out", out, "--num-cpus", "2"])
    from test_batch import decisions_equal

    decisions_equal(run_log, out / "surveys" / "hostile" / "decisions.jsonl")
    linked = records(out / "surveys" / "linked" / "decisions.jsonl")
    assert len(linked) == 1, "the linked survey folder is refused, not listed"
    assert linked[0]["fail_safe_cause"] == f"camera down: frame {archive / 'linked'}{link_why}"
    assert not linked[0]["decision"]["deploy"]

    # The same entries through a manifest: the same refusals, word for word.
    man = archive / "manifest.csv"
    entries = sorted(hostile.glob("*.jpg"))
    man.write_text("uri,survey\n" + "".join(f"{p},m\n" for p in entries))
    out2 = tmp_path / "out2"
    rgs_batch([PROFILE, man, "--out", out2, "--num-cpus", "2"])
    got = {r["frames"][0]["source"]: r.get("fail_safe_cause") for r in records(out2 / "surveys" / "m" / "decisions.jsonl")}
    assert sorted(got) == sorted(str(p) for p in entries)
    for name in ("zz-passwd.jpg", "zz-outside.jpg"):
        assert got[str(hostile / name)] == cause[str(hostile / name)]
    assert sum(c is not None for c in got.values()) == 2, got

    texts = [run_log.read_text()] + [p.read_text() for o in (out, out2) for p in o.rglob("*.jsonl")]
    texts += [(o / "summary.json").read_text() for o in (out, out2)]
    for mark in passwd_marks():
        assert all(mark not in t for t in texts), f"a record carries /etc/passwd ({mark!r})"


def _fifo(p: Path) -> Path:
    os.mkfifo(p)
    return p


BAD_MANIFESTS = {
    "empty": (lambda d, f: b"", "the manifest is empty"),
    "blank": (lambda d, f: b"\n\n", "the manifest is empty"),
    "header-only": (lambda d, f: b"uri,survey\n", "the manifest has a header but no rows"),
    "binary": (lambda d, f: bytes(range(256)) * 4, "row 1, column 1: a NUL byte"),
    "latin-1": (lambda d, f: f"uri,survey\n{f},caf\xe9\n".encode("latin-1"), "row 2, column 2: not UTF-8 text"),
    "empty-survey": (lambda d, f: f"uri,survey\n{f},a\n{f},\n".encode(), "row 3, column `survey`: an empty survey id"),
    "blank-survey": (lambda d, f: f'uri,survey\n{f},"  "\n'.encode(), "row 2, column `survey`: an empty survey id"),
    "no-uri": (lambda d, f: f"file,survey\n{f},a\n".encode(), "row 1 (the header): no `uri` column"),
    "no-survey": (lambda d, f: f"uri\n{f}\n".encode(), "row 1 (the header): no `survey` column"),
    "empty-uri": (lambda d, f: f"uri,survey\n{f},a\n,a\n".encode(), "row 3, column `uri`: an empty uri"),
    "bad-time": (
        lambda d, f: f"uri,survey,timestamp\n{f},a,1797000000000\n{f},a,yesterday\n".encode(),
        "row 3, column `timestamp`: 'yesterday' is not a time",
    ),
    "bad-lat": (lambda d, f: f"uri,survey,lat\n{f},a,north\n".encode(), "row 2, column `lat`: 'north' is not a number"),
    "ragged": (lambda d, f: f"uri,survey\n{f},a\n{f},a,b,c\n".encode(), "row 3, column 3: 4 fields where the header has 2"),
    "unknown-camera": (lambda d, f: f"uri,survey,camera\n{f},a,port\n".encode(), "row 2, column `camera`: camera `port`"),
    "fifo": (None, "not a regular file"),
    "missing": (None, "no such manifest or folder"),
}


@pytest.mark.parametrize("case", sorted(BAD_MANIFESTS))
def test_a_bad_manifest_is_one_message_naming_file_row_and_column(case, tmp_path):
    make, want = BAD_MANIFESTS[case]
    frame = tmp_path / "f.jpg"
    frame.write_bytes(b"\xff\xd8\xff\xd9")
    man = tmp_path / "manifest.csv"
    if case == "fifo":
        _fifo(man)
    elif make is not None:
        man.write_bytes(make(tmp_path, frame))
    out = tmp_path / "out"
    r = rgs_batch([PROFILE, man, "--out", out], check=False)
    assert r.returncode == 2, (r.returncode, r.stderr)
    assert "Traceback" not in r.stderr, r.stderr
    msg = [l for l in r.stderr.splitlines() if l.startswith("rgs-batch: error: ")]
    assert len(msg) == 1, r.stderr
    assert msg[0].startswith(f"rgs-batch: error: {man}: "), msg
    assert want in msg[0], msg
    assert not out.exists(), "nothing is written for a manifest the job refuses"
