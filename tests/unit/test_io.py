"""vadlab.io: the folder lock, atomic writes with unique temporary names, out-of-space as one
line, content hashes, memory estimates, output names (issue #12, items 1, 6, 7)."""

from __future__ import annotations

import errno
import json
import multiprocessing as mp
import os
import subprocess
import sys
import textwrap

import pandas as pd
import pyarrow.parquet as pq
import pytest

from vadlab import io as vio
from vadlab.errors import InputError


def _lock_in_child(folder, conn):
    try:
        with vio.output_lock(folder):
            conn.send("locked")
    except InputError as exc:
        conn.send(str(exc))


def test_output_lock_is_exclusive_between_processes_and_reentrant_within_one(tmp_path):
    out = tmp_path / "study"
    with vio.output_lock(out):
        with vio.output_lock(out):                     # the CLI and the workflow both take it
            assert vio.holds_lock(out)
        assert vio.holds_lock(out)
        parent, child = mp.get_context("spawn").Pipe()
        p = mp.get_context("spawn").Process(target=_lock_in_child, args=(out, child))
        p.start()
        p.join(60)
        msg = parent.recv()
        assert "is in use by another vadlab process" in msg and str(out) in msg
        assert "\n" not in msg
    assert not vio.holds_lock(out)
    p = mp.get_context("spawn").Process(target=_lock_in_child, args=(out, child))
    p.start()
    p.join(60)
    assert parent.recv() == "locked"                   # released when the run ends


def test_lock_of_a_killed_process_is_released(tmp_path):
    out = tmp_path / "o"
    code = textwrap.dedent(f"""
        import os, signal, sys
        from vadlab.io import output_lock
        with output_lock({str(out)!r}):
            print("held", flush=True)
            os.kill(os.getpid(), signal.SIGKILL)
    """)
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.stdout.strip() == "held" and r.returncode == -9
    with vio.output_lock(out):                          # the kernel dropped the dead lock
        pass


def test_atomic_write_keeps_the_old_file_when_the_writer_fails(tmp_path):
    target = tmp_path / "results.csv"
    target.write_text("good\n")
    with pytest.raises(RuntimeError):
        with vio.atomic_path(target) as tmp:
            tmp.write_text("half")
            raise RuntimeError("killed mid-write")
    assert target.read_text() == "good\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["results.csv"]


def _write_many(args):
    path, tag, n = args
    for i in range(n):
        vio.write_text(path, f"{tag}:{i}\n" * 2000)
    return tag


def test_concurrent_writers_never_share_a_temporary_name(tmp_path):
    """Two processes writing the same file: every read sees one whole version (the old
    fixed name ``x.tmp`` let one process rename the other's half-written file)."""
    target = tmp_path / "config.toml"
    ctx = mp.get_context("fork")
    with ctx.Pool(2) as pool:
        res = pool.map_async(_write_many, [(target, "a", 150), (target, "b", 150)])
        seen = 0
        while not res.ready():
            if target.exists():
                lines = target.read_text().splitlines()
                assert len(lines) == 2000 and len(set(lines)) == 1, "a mixed or partial file"
                seen += 1
        assert sorted(res.get()) == ["a", "b"]
    assert seen > 0
    assert [p.name for p in tmp_path.iterdir()] == ["config.toml"]   # no temporary left


def test_temporary_names_are_unique(tmp_path):
    target = tmp_path / "x.parquet"
    with vio.atomic_path(target) as a, vio.atomic_path(target) as b:
        assert a != b and a.parent == b.parent == tmp_path
        assert vio.is_tmp_name(a.name) and vio.is_tmp_name(b.name)
        a.write_text("1")
        b.write_text("2")
    assert target.read_text() == "1"                    # the last rename wins, whole


def test_out_of_space_is_one_line_and_replaces_nothing_simulated(tmp_path, monkeypatch):
    """ENOSPC simulated by a writer that writes part of the file, then fails as a full disk
    does (the real-disk version is below)."""
    target = tmp_path / "results.parquet"
    vio.write_parquet(pd.DataFrame({"a": [1, 2, 3]}), target)
    good = target.read_bytes()

    def full_disk(table, where, **kw):
        with open(where, "wb") as fh:
            fh.write(b"PAR1 half a file")
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(vio.pq, "write_table", full_disk)
    with pytest.raises(InputError) as exc:
        vio.write_parquet(pd.DataFrame({"a": [4, 5, 6]}), target)
    msg = str(exc.value)
    assert msg.startswith("out: no space left on the device writing") and "\n" not in msg
    assert target.read_bytes() == good
    assert [p.name for p in tmp_path.iterdir()] == ["results.parquet"]


def test_out_of_space_on_a_real_full_disk(tiny_disk, fill_disk):
    target = tiny_disk / "results.parquet"
    vio.write_parquet(pd.DataFrame({"a": range(100)}), target)
    good = target.read_bytes()
    fill_disk(tiny_disk)
    big = pd.DataFrame({"a": range(200_000), "b": [0.5] * 200_000})
    with pytest.raises(InputError, match="^out: no space left on the device"):
        vio.write_parquet(big, target)
    with pytest.raises(InputError, match="^out: no space left on the device"):
        vio.write_text(tiny_disk / "report.html", "x" * 1_000_000)
    assert target.read_bytes() == good
    assert sorted(p.name for p in tiny_disk.iterdir()) == ["filler.bin", "results.parquet"]


def test_parquet_metadata_and_field_metadata(tmp_path):
    path = vio.write_parquet(pd.DataFrame({"sae_mmHg": [1.0]}), tmp_path / "r.parquet",
                             {"vadlab.x": json.dumps({"k": 1})},
                             {"sae_mmHg": {"unit": "mmHg"}})
    schema = pq.read_schema(path)
    assert json.loads(schema.metadata[b"vadlab.x"]) == {"k": 1}
    assert b"pandas" in schema.metadata
    assert schema.field("sae_mmHg").metadata == {b"unit": b"mmHg"}
    assert pd.read_parquet(path)["sae_mmHg"].tolist() == [1.0]


def test_file_sha256_tracks_content(tmp_path):
    f = tmp_path / "p.toml"
    f.write_text("a = 1\n")
    h1 = vio.file_sha256(f)
    f.write_text("a = 2\n")
    assert vio.file_sha256(f) != h1 and len(h1) == 64
    with pytest.raises(InputError, match="cannot read file"):
        vio.file_sha256(tmp_path / "missing.toml")


def test_memory_estimate_refuses_with_the_estimate():
    with pytest.raises(InputError) as exc:
        vio.check_memory(3e15, "duration", "1e+12 samples", limit=24e9)
    msg = str(exc.value)
    assert msg == ("duration: needs about 3 PB of memory (1e+12 samples), more than the "
                   "24 GB available")
    vio.check_memory(1e6, "duration", "small", limit=24e9)
    assert vio.available_memory_bytes() > 1e8


def test_out_name_must_be_valid_utf8(tmp_path):
    bad = os.fsdecode(os.fsencode(str(tmp_path)) + b"/r\xe9sults")
    with pytest.raises(InputError) as exc:
        vio.check_out_name(bad)
    assert "not valid UTF-8" in str(exc.value) and "\n" not in str(exc.value)
    with pytest.raises(InputError, match="not valid UTF-8"):
        vio.prepare_output_dir(bad, "simulate")
    assert list(tmp_path.iterdir()) == []


def test_foreign_folder_check_ignores_only_vadlab_bookkeeping(tmp_path):
    out = tmp_path / "o"
    out.mkdir()
    (out / vio.LOCK_NAME).write_text("")
    (out / ".x.parquet.abc.vadlab.tmp").write_text("")    # a crashed write's leftover
    vio.check_foreign(out, "study")                         # still "empty"
    (out / "notes.txt").write_text("mine")
    with pytest.raises(InputError, match="was not written by vadlab"):
        vio.check_foreign(out, "study")


def test_a_users_hidden_tmp_file_is_content_not_vadlab_bookkeeping(tmp_path):
    """Issue 24 (minor): ``.mine.tmp`` is the user's; only ``.<name>.<random>.vadlab.tmp``
    (what atomic_path makes) is vadlab's."""
    out = tmp_path / "o"
    out.mkdir()
    (out / ".mine.tmp").write_text("my notes")
    assert not vio.is_tmp_name(".mine.tmp")
    assert [p.name for p in vio.folder_content(out)] == [".mine.tmp"]
    with pytest.raises(InputError, match="was not written by vadlab"):
        vio.check_foreign(out, "study")
    with vio.atomic_path(tmp_path / "r.csv") as tmp:
        assert vio.is_tmp_name(tmp.name)
        tmp.write_text("x")


@pytest.mark.parametrize("umask", [0o022, 0o002, 0o077])
def test_written_files_follow_the_process_umask(tmp_path, umask):
    """Issue 24 (minor): outputs were 0600 (mkstemp's private mode); they get what a new
    file gets under the umask, so a lab group can read each other's results."""
    old = os.umask(umask)
    try:
        assert vio.process_umask() == umask
        paths = [vio.write_text(tmp_path / "a.txt", "x"),
                 vio.write_csv(pd.DataFrame({"a": [1]}), tmp_path / "b.csv"),
                 vio.write_parquet(pd.DataFrame({"a": [1]}), tmp_path / "c.parquet")]
        vio.write_text(tmp_path / "a.txt", "again")               # a replaced file too
    finally:
        os.umask(old)
    for p in paths:
        assert (p.stat().st_mode & 0o777) == 0o666 & ~umask, p.name


def _not_ours(path):
    return False


def test_check_out_file_refuses_folders_foreign_files_and_bad_names(tmp_path):
    ours = tmp_path / "mine.toml"
    ours.write_text("x = 1\n")
    assert vio.check_out_file(ours, ".toml", lambda p: True, "preset") == ours
    assert vio.check_out_file(tmp_path / "new.toml", ".toml", _not_ours, "preset")
    cases = {
        tmp_path / "unrelated.csv": "must be a .toml file name",
        ours: "exists and is not a preset written by vadlab",
        tmp_path / "missing" / "p.toml": "does not exist",
    }
    (tmp_path / "folder.toml").mkdir()
    cases[tmp_path / "folder.toml"] = "is a folder"
    cases[os.fsdecode(os.fsencode(str(tmp_path)) + b"/p\xe9.toml")] = "not valid UTF-8"
    for path, why in cases.items():
        with pytest.raises(InputError) as exc:
            vio.check_out_file(path, ".toml", _not_ours, "preset")
        assert str(exc.value).startswith("out:") and why in str(exc.value), path
        assert "\n" not in str(exc.value)


def test_read_input_returns_the_bytes_it_hashed(tmp_path):
    f = tmp_path / "p.toml"
    f.write_text("spread = 0.2\n")
    data, sha = vio.read_input(f, "patient-parameters file")
    assert sha == vio.file_sha256(f) and vio.parse_toml(data, f) == {"spread": 0.2}
    with pytest.raises(InputError, match="not found"):
        vio.read_input(tmp_path / "nope.toml", "patient-parameters file")
    with pytest.raises(InputError, match="not valid TOML"):
        vio.parse_toml(b"= =", f)


def test_read_toml_parses_a_file_once_and_hands_each_caller_its_own_copy(tmp_path):
    import os

    from vadlab.io import read_toml

    f = tmp_path / "p.toml"
    f.write_text('name = "a"\n[parameters]\nx = { value = 1.0, source = "s" }\n')
    first = read_toml(f, "parameter file")
    first["parameters"]["x"]["value"] = 99.0           # a caller editing its copy
    assert read_toml(f, "parameter file")["parameters"]["x"]["value"] == 1.0
    # a file changed on disk is read again (same size: the modification time tells)
    f.write_text('name = "b"\n[parameters]\nx = { value = 2.0, source = "s" }\n')
    st = f.stat()
    os.utime(f, ns=(st.st_atime_ns, st.st_mtime_ns + 1_000_000))
    again = read_toml(f, "parameter file")
    assert again["name"] == "b" and again["parameters"]["x"]["value"] == 2.0
    with pytest.raises(InputError, match="unknown key"):
        read_toml(f, "parameter file", allowed={"name"})
