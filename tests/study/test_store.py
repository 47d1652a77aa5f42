"""Studies that survive: kill a run, resume it, get the uninterrupted result; bad stores."""

import hashlib
import json
import os
import signal
import sqlite3
import subprocess
import sys
import time

import numpy as np
import pytest

import twintune as tt
from twintune.cli import main
from twintune.study import Store, StoreError, compare, tune
from twintune.tuning import TuningProblem

# the default reference: about 0.1 s an iteration, so a signal lands in the middle
TUNE = ["tune", "--method", "gwo", "--seed", "4", "--pop", "20", "--budget", "500"]


def _as_from_a_terminal() -> None:
    # a child of a background job inherits SIGINT as ignored; a terminal's Ctrl-C is not
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _cli(*args: str, **kw) -> subprocess.Popen:
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    return subprocess.Popen(
        [sys.executable, "-m", "twintune.cli", *args],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=_as_from_a_terminal,
        **kw,
    )


def _committed(db) -> int:
    if not db.exists():
        return 0
    try:
        con = sqlite3.connect(f"file:{db}?mode=ro", uri=True, timeout=1)
        try:
            return con.execute("SELECT COUNT(DISTINCT iteration) FROM evaluations").fetchone()[0]
        finally:
            con.close()
    except sqlite3.Error:
        return 0


def _wait_for(db, iterations: int, proc, limit: float = 120.0) -> None:
    t0 = time.monotonic()
    while _committed(db) < iterations:
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() - t0 < limit, "the run did not get going"
        time.sleep(0.02)


@pytest.fixture(scope="module")
def uninterrupted():
    proc = subprocess.run(
        [sys.executable, "-m", "twintune.cli", *TUNE, "--json"],
        capture_output=True,
        text=True,
        check=True,
    )
    return json.loads(proc.stdout)


def _same_run(a: dict, b: dict) -> None:
    assert a["best_gains"] == b["best_gains"]
    assert a["best_cost"] == b["best_cost"]
    assert a["history"]["best_cost"] == b["history"]["best_cost"]
    assert a["history"]["nfev"] == b["history"]["nfev"]
    assert a["metrics"] == b["metrics"] and a["nfev"] == b["nfev"] == 500


@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGINT, signal.SIGTERM])
def test_killed_run_resumes_to_the_uninterrupted_result(tmp_path, uninterrupted, sig):
    db = tmp_path / "study.db"
    url = f"sqlite:///{db}"
    proc = _cli(*TUNE, "--store", url, "--study", "s")
    _wait_for(db, 5, proc)
    proc.send_signal(sig)
    proc.communicate(timeout=60)
    if sig != signal.SIGKILL:
        assert proc.returncode == 130  # stopped cleanly, kept what it had
    done = _committed(db)
    assert 5 <= done < 25, "killed in the middle"
    with Store(url, readonly=True) as st:
        study = st.study("s")
        run = st.runs(study.id)[0]
        assert run.state in ("running", "interrupted")
        before = st.batches(run.id)
    resumed = subprocess.run(
        [
            sys.executable,
            "-m",
            "twintune.cli",
            "tune",
            "--store",
            url,
            "--study",
            "s",
            "--resume",
            "--json",
        ],
        capture_output=True,
        text=True,
        check=True,
    )
    _same_run(json.loads(resumed.stdout), uninterrupted)
    with Store(url, readonly=True) as st:
        study = st.study("s")
        run = st.runs(study.id)[0]
        assert study.state == "finished" and run.state == "finished"
        after = st.batches(run.id)
        assert st.counts(run.id) == (500, 25)  # nothing lost, nothing twice
    for it, (X, c, _m) in before.items():  # committed evaluations were kept as they were
        np.testing.assert_array_equal(after[it][0], X)
        np.testing.assert_array_equal(after[it][1], c)


def test_reading_while_another_process_writes(tmp_path, capsys):
    db = tmp_path / "live.db"
    url = f"sqlite:///{db}"
    proc = _cli(*TUNE, "--store", url, "--study", "live")
    _wait_for(db, 2, proc)
    seen = []
    while proc.poll() is None and len(seen) < 30:
        assert main(["studies", "show", url, "live", "--json"]) == 0
        seen.append(json.loads(capsys.readouterr().out)["runs"][0]["evaluations"])
        time.sleep(0.05)
    proc.communicate(timeout=120)
    assert proc.returncode == 0
    assert seen and seen == sorted(seen) and seen[0] >= 40
    assert main(["studies", "list", url]) == 0 and "live" in capsys.readouterr().out


def _digest(path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _assert_untouched(path, digest):
    assert _digest(path) == digest
    assert not path.with_name(path.name + "-wal").exists()
    assert not path.with_name(path.name + "-journal").exists()


def test_a_file_that_is_not_a_store(tmp_path, capsys):
    path = tmp_path / "notes.db"
    path.write_text("these are my notes\n")
    d = _digest(path)
    with pytest.raises(StoreError, match="is not a twintune store"):
        Store(f"sqlite:///{path}")
    assert main([*TUNE[:1], "--budget", "20", "--store", f"sqlite:///{path}", "--study", "x"]) == 2
    assert "is not a twintune store" in capsys.readouterr().err
    _assert_untouched(path, d)


def test_another_sqlite_database(tmp_path):
    path = tmp_path / "other.db"
    con = sqlite3.connect(path)
    con.execute("CREATE TABLE customers (name TEXT)")
    con.commit()
    con.close()
    d = _digest(path)
    with pytest.raises(StoreError, match="an SQLite database but not a twintune store"):
        Store(f"sqlite:///{path}")
    _assert_untouched(path, d)


def test_a_store_from_a_newer_schema(tmp_path):
    path = tmp_path / "new.db"
    Store(f"sqlite:///{path}").close()
    con = sqlite3.connect(path)
    con.execute("UPDATE meta SET value = '99' WHERE key = 'schema_version'")
    con.commit()
    con.execute("PRAGMA wal_checkpoint(TRUNCATE)")
    con.execute("PRAGMA journal_mode = DELETE")
    con.close()
    d = _digest(path)
    with pytest.raises(
        StoreError, match="written by a newer twintune \\(schema 99; this version reads up to 1\\)"
    ):
        Store(f"sqlite:///{path}")
    _assert_untouched(path, d)


def test_a_store_locked_by_another_writer(tmp_path):
    path = tmp_path / "busy.db"
    Store(f"sqlite:///{path}").close()
    holder = sqlite3.connect(path, isolation_level=None)
    holder.execute("BEGIN EXCLUSIVE")  # another writer in the middle of a transaction
    try:
        d = _digest(path)
        with pytest.raises(StoreError, match="is locked by another writer"):
            Store(f"sqlite:///{path}", timeout=0.2)
        assert _digest(path) == d
    finally:
        holder.execute("ROLLBACK")
        holder.close()


def test_a_corrupted_store(tmp_path):
    path = tmp_path / "broken.db"
    with Store(f"sqlite:///{path}") as st:
        st.create_study("a", {})
    con = sqlite3.connect(path)
    con.execute("PRAGMA wal_checkpoint(TRUNCATE)")
    con.execute("PRAGMA journal_mode = DELETE")
    con.close()
    data = bytearray(path.read_bytes())
    data[100:] = bytes((i * 37) % 251 for i in range(len(data) - 100))  # header kept
    path.write_bytes(bytes(data))
    d = _digest(path)
    with pytest.raises(StoreError, match="corrupted|cannot be read|not a twintune store"):
        Store(f"sqlite:///{path}")
    _assert_untouched(path, d)


def test_missing_folder_and_bad_urls(tmp_path):
    with pytest.raises(StoreError, match="the folder .* does not exist"):
        Store(f"sqlite:///{tmp_path}/no/such/dir/s.db")
    with pytest.raises(StoreError, match="store must be a URL like sqlite:///"):
        Store(str(tmp_path / "s.db"))
    with pytest.raises(StoreError, match="does not exist"):
        Store(f"sqlite:///{tmp_path}/none.db", readonly=True)


@pytest.fixture(params=["memory", "file"])
def store(request, tmp_path):
    url = "sqlite:///:memory:" if request.param == "memory" else f"sqlite:///{tmp_path}/s.db"
    with Store(url) as st:
        yield st


def test_a_study_name_is_data(store):
    hostile = "x'); DROP TABLE studies; --"
    store.create_study(hostile, {"command": "tune"})
    store.create_study("plain", {"command": "tune"})
    assert [s.name for s in store.studies()] == [hostile, "plain"]
    assert store.study(hostile).provenance == {"command": "tune"}
    with pytest.raises(StoreError, match="already exists"):
        store.create_study(hostile, {})


def test_records_and_immutable_finished_runs(store):
    study = store.create_study("s", {})
    run = store.run(study.id, "gwo", 1, {"budget": 4})
    X = np.arange(12.0).reshape(2, 6) / 7
    store.record(run.id, 0, X, np.array([1.5, 0.25]), np.ones((2, 10)), {"a": [1, 2]}, 2)
    X2, c2, m2 = store.batches(run.id)[0]
    np.testing.assert_array_equal(X2, X)  # doubles round-trip exactly
    assert c2.tolist() == [1.5, 0.25] and store.checkpoints(run.id)[0] == (2, {"a": [1, 2]})
    with pytest.raises(StoreError, match="other settings \\(budget\\)"):
        store.run(study.id, "gwo", 1, {"budget": 5})
    store.finish_run(run.id, {"done": True})
    with pytest.raises(StoreError, match="finished records are never written"):
        store.record(run.id, 1, X, np.zeros(2), np.zeros((2, 10)), None, 4)
    assert store.run(study.id, "gwo", 1, {"budget": 4}).result == {"done": True}


def test_tune_resumes_every_method_bit_for_bit(store, short_ref):
    problem = TuningProblem(tt.Twin(), short_ref)
    study = store.create_study("all", {})
    for method in ("gwo", "pso", "de", "cmaes", "random", "nelder-mead"):
        plain = tune(problem, method, seed=2, pop_size=6, iterations=5)

        def stop_after_two(p, calls=[]):  # noqa: B006 - a fresh list per method, on purpose
            calls.append(p)
            if len(calls) == 2:
                raise KeyboardInterrupt

        cut = tune(
            problem,
            method,
            seed=2,
            pop_size=6,
            iterations=5,
            store=store,
            study=study,
            progress=stop_after_two,
            catch_interrupt=True,
        )
        assert cut.interrupted
        done = tune(problem, method, seed=2, pop_size=6, iterations=5, store=store, study=study)
        np.testing.assert_array_equal(done.result.x, plain.result.x)
        assert done.result.history.best == plain.result.history.best, method
        assert done.cost == plain.cost and done.metrics == plain.metrics


def test_compare_resumes_without_rerunning_finished_methods(tmp_path):
    url = f"sqlite:///{tmp_path}/c.db"
    ref = tt.references.reversal_test(cycles=1)
    plain = compare(methods=("finetune", "gwo"), budget=40, reference=ref)

    def stop_at_gwo(kind, method, seed, payload):
        if kind == "start" and method == "gwo":
            raise KeyboardInterrupt

    with Store(url) as st:
        study = st.create_study("c", {"command": "compare"})
        cut = compare(
            methods=("finetune", "gwo"),
            budget=40,
            reference=ref,
            store=st,
            study=study,
            on_event=stop_at_gwo,
        )
        assert cut.interrupted and [r.method for r in cut.runs] == ["finetune"]
        ft_started = st.runs(study.id)[0].started
        done = compare(methods=("finetune", "gwo"), budget=40, reference=ref, store=st, study=study)
        assert st.runs(study.id)[0].started == ft_started  # the same FT record, not rerun
    for a, b in zip(done.runs, plain.runs, strict=True):
        assert a.gains == b.gains and a.twin == b.twin and a.machine == b.machine


def test_cli_store_errors(tmp_path, capsys):
    url = f"sqlite:///{tmp_path}/e.db"
    assert main(["tune", "--budget", "20", "--reference", "reversal", "--study", "x"]) == 2
    assert "--study and --resume need --store" in capsys.readouterr().err
    assert main(["tune", "--budget", "20", "--reference", "reversal", "--store", url]) == 2
    assert "--store needs --study NAME" in capsys.readouterr().err
    assert main(["tune", "--store", url, "--study", "nope", "--resume"]) == 2
    assert "there is no study 'nope'" in capsys.readouterr().err
    assert (
        main(["tune", "--budget", "20", "--reference", "reversal", "--store", url, "--study", "a"])
        == 0
    )
    capsys.readouterr()
    assert main(["tune", "--store", url, "--study", "a", "--resume", "--seed", "9"]) == 2
    assert "--seed: study 'a' was started with 1, got 9" in capsys.readouterr().err
    assert main(["compare", "--store", url, "--study", "a", "--resume"]) == 2
    assert "was made by `twintune tune`" in capsys.readouterr().err
    assert main(["studies", "show", url, "zzz"]) == 2
    assert "there is no study 'zzz'" in capsys.readouterr().err
    out = tmp_path / "a.csv"
    assert main(["studies", "export", url, "a", "--csv", "-o", str(out)]) == 0
    lines = out.read_text().splitlines()
    assert lines[0].startswith("method,seed,iteration,idx,Kp_pos") and len(lines) == 21
