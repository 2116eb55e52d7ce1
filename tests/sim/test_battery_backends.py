"""Batteries on both backends, results files and resume, sweeps (SPEC 16.5).

Real short runs (1-2.5 s of simulated time). One local Ray cluster of 2 CPUs serves the whole
module (its start-up is the slow part); the resume test kills a real `walker sim battery`
process with SIGKILL.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from typer.testing import CliRunner

from walker.cli.app import app
from walker.core.config import WalkerConfig
from walker.errors import ConfigError, InputError
from walker.sim.battery import battery_tasks, run_battery, summarise_settings
from walker.sim.battery_file import open_battery_file, read_runs, repair_cut_tail
from walker.sim.parallel import ProcessBackend
from walker.sim.scenario import find_scenario
from walker.sim.sweep import parse_sweep, split_values, sweep_settings

WALL_CLOCK_FIELDS = ("wall_time_s", "real_time_factor", "controller_cycle_ms")
"""What a run's JSON may differ in between two machines, processes or backends."""

runner = CliRunner()


def invoke(*args):
    return runner.invoke(app, ["sim", "battery", *args])


def one_line_error(result) -> str:
    lines = [ln for ln in result.stderr.splitlines() if ln.strip()]
    assert result.exit_code == 2 and len(lines) == 1, (result.exit_code, result.stderr)
    return lines[0]


def without_wall_clock(run: dict) -> dict:
    return {k: v for k, v in run.items() if k not in WALL_CLOCK_FIELDS}


def base_tasks(names=("wall-diagonal", "near-wall"), seeds=2, duration_s=1.0, **kwargs):
    settings = sweep_settings(parse_sweep(kwargs.pop("sweep", ())), WalkerConfig())
    return battery_tasks([find_scenario(n) for n in names], seeds, settings,
                         duration_s=duration_s, **kwargs)


@pytest.fixture(scope="module")
def ray_cluster():
    """One local 2-CPU cluster for the module, started the way the backend starts one; every
    battery below finds it running and leaves it so."""
    ray = pytest.importorskip("ray")
    from walker.sim.ray_backend import RayBackend

    found = ray.is_initialized()  # another module's cluster: used as found, left running
    with RayBackend(jobs=2, n_tasks=2) as backend:
        assert found or backend.workers == 2
        yield backend
    assert ray.is_initialized() is found  # a cluster the backend started, it shut down


# -- the same runs on Ray and on the process pool -----------------------------------------------

@pytest.fixture(scope="module")
def both_backends(ray_cluster):
    """The same battery (2 scenarios x 2 seeds, 2.5 s each) on the pool and on Ray, through
    `run_battery` as other commands call it."""
    scenarios = [find_scenario("wall-diagonal"), find_scenario("near-wall")]
    out = {}
    for backend in ("process", "ray"):
        runs: list[dict] = []
        rows = run_battery(scenarios, 2, 2, WalkerConfig(), on_done=runs.append,
                           controller="iwalk", duration_s=2.5, backend=backend)
        out[backend] = (rows, {(r["scenario"], r["seed"]): r for r in runs})
    return out


def test_ray_runs_are_the_process_pools_runs(both_backends):
    pool_rows, pool_runs = both_backends["process"]
    ray_rows, ray_runs = both_backends["ray"]
    assert sorted(pool_runs) == sorted(ray_runs) == [
        ("near-wall", 0), ("near-wall", 1), ("wall-diagonal", 0), ("wall-diagonal", 1)]
    for key, run in pool_runs.items():
        assert without_wall_clock(ray_runs[key]) == without_wall_clock(run), key
    # The comparison can fail: the seeds draw different users, so their runs differ.
    assert without_wall_clock(pool_runs[("near-wall", 0)]) != \
        without_wall_clock(pool_runs[("near-wall", 1)])
    assert pool_runs[("wall-diagonal", 1)]["distance_m"] > 0.1
    assert [r.scenario for r in pool_rows] == [r.scenario for r in ray_rows] == [
        "wall-diagonal", "near-wall"]
    for a, b in zip(pool_rows, ray_rows, strict=True):
        assert a.runs == b.runs == 2
        assert {**a.to_json(), "real_time_factor": None} == {**b.to_json(),
                                                             "real_time_factor": None}


def test_rows_do_not_depend_on_the_finishing_order(both_backends):
    _, runs = both_backends["process"]
    tasks = base_tasks(duration_s=2.5)
    by_key = {t.key: runs[(t.scenario.name, t.seed)] for t in tasks}
    backwards = dict(reversed(list(by_key.items())))
    assert list(backwards) != list(by_key)
    (forward,) = summarise_settings(tasks, by_key)
    (reverse,) = summarise_settings(tasks, backwards)
    assert forward == reverse
    assert [r.scenario for r in forward.rows] == ["wall-diagonal", "near-wall"]


def test_ray_battery_from_the_command_line(ray_cluster, tmp_path):
    out = tmp_path / "ray.jsonl"
    r = invoke("forward-medium", "--seeds", "2", "--duration", "1", "--backend", "ray",
               "--controller", "admittance", "--out", str(out), "--json")
    assert r.exit_code in (0, 1), r.stderr
    d = json.loads(r.stdout)
    assert d["backend"] == "ray" and d["jobs"] == ray_cluster.workers
    assert d["runs"] == d["runs_new"] == 2
    lines = [json.loads(line) for line in out.read_text().splitlines()]
    assert sorted(line["key"]["seed"] for line in lines) == [0, 1]
    assert {line["key"]["controller"] for line in lines} == {"admittance"}
    assert {line["run"]["controller"] for line in lines} == {"admittance"}


def test_ray_missing_is_one_line(monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)  # `import ray` now fails as if not installed
    line = one_line_error(invoke("wall-diagonal", "--backend", "ray"))
    assert 'pip install "walker[ray]"' in line


def test_an_address_nothing_answers_at_is_refused_at_once():
    pytest.importorskip("ray")
    line = one_line_error(invoke("wall-diagonal", "--backend", "ray", "--address",
                                 "127.0.0.1:1"))
    assert "--address 127.0.0.1:1: no Ray cluster answers there" in line


@pytest.mark.parametrize("args, needle", [
    (["--backend", "dask"], "--backend 'dask': expected one of process, ray"),
    (["--address", "auto"], "--address is the address of a Ray cluster"),
    (["--resume"], "--resume needs --out"),
    (["--controller", "nosuch"], "--controller 'nosuch'"),
    (["--duration", "0"], "--duration must be > 0"),
])
def test_bad_options_are_refused_before_running(args, needle):
    assert needle in one_line_error(invoke("wall-diagonal", *args))


# -- the process pool: streaming, stopping, dying with the battery ------------------------------

def _pid_after(seconds: float) -> int:
    time.sleep(seconds)
    return os.getpid()


def _gone(pid: int) -> bool:
    """No such process, or a zombie (its parent died; nobody has reaped it yet)."""
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] == "Z"
    except FileNotFoundError:
        return True


@pytest.mark.timeout(60)
def test_pool_results_stream_and_stopping_ends_the_workers():
    backend = ProcessBackend(jobs=2, n_tasks=4)
    assert backend.workers == 2
    stream = backend.run_unordered(_pid_after, [0.0, 600.0, 600.0, 0.0])
    first_index, pid = next(stream)
    assert first_index in (0, 3)  # a finished run comes first, whatever its place
    stream.close()  # as on Ctrl-C: the 600 s runs are ended, not waited for
    assert _gone(pid)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="PR_SET_PDEATHSIG is Linux's")
def test_pool_workers_die_with_a_killed_battery():
    script = (
        "import os, sys, time\n"
        "from walker.sim.parallel import ProcessBackend\n"
        "def pid_after(s):\n    time.sleep(s)\n    return os.getpid()\n"
        "stream = ProcessBackend(2, 4).run_unordered(pid_after, [0.5, 0.5, 600, 600])\n"
        "for _ in range(2):\n    print(next(stream)[1], flush=True)\n"
        "next(stream)\n")
    proc = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, text=True)
    workers = {int(proc.stdout.readline()), int(proc.stdout.readline())}
    try:
        assert len(workers) == 2 and not any(_gone(pid) for pid in workers)
        proc.kill()  # SIGKILL to the parent alone
        proc.wait(timeout=10)
        deadline = time.monotonic() + 10
        while not all(_gone(pid) for pid in workers) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert all(_gone(pid) for pid in workers)
    finally:
        for pid in workers:
            if not _gone(pid):
                os.kill(pid, signal.SIGKILL)


# -- results files: streaming, resume after SIGKILL, repair ---------------------------------------

def complete_lines(path: Path) -> list[bytes]:
    data = path.read_bytes()
    return data[:data.rfind(b"\n") + 1].splitlines(keepends=True)


def test_resume_after_sigkill_runs_every_task_exactly_once(tmp_path):
    out = tmp_path / "battery.jsonl"
    cmd = [sys.executable, "-m", "walker.cli", "sim", "battery", "wall-diagonal", "near-wall",
           "--seeds", "4", "--duration", "1", "--jobs", "2", "--out", str(out)]
    # Its own session, so that the kill reaches the battery's workers too.
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)
    try:
        deadline = time.monotonic() + 90
        while not (out.exists() and b"\n" in out.read_bytes()):
            assert proc.poll() is None, "the battery ended before writing a line"
            assert time.monotonic() < deadline, "no line written in 90 s"
            time.sleep(0.01)
        assert proc.poll() is None, "the battery finished before it could be killed"
        os.killpg(proc.pid, signal.SIGKILL)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
    kept = complete_lines(out)
    assert 1 <= len(kept) < 8
    # As if the kill had also cut a line in the middle of writing it.
    with open(out, "ab") as f:
        f.write(kept[0][: len(kept[0]) // 2])

    again = subprocess.run([*cmd, "--resume", "--json"], capture_output=True, text=True,
                           timeout=120)
    assert "last line was cut off" in again.stderr
    assert f"{len(kept)} of 8 runs already done" in again.stderr
    lines = out.read_bytes().splitlines(keepends=True)
    assert lines[:len(kept)] == kept  # what was written before the kill is untouched
    records = [json.loads(line) for line in lines]
    keys = [(r["key"]["scenario"], r["key"]["seed"]) for r in records]
    assert len(keys) == len(set(keys)) == 8
    assert set(keys) == {(sc, seed) for sc in ("wall-diagonal", "near-wall") for seed in range(4)}
    d = json.loads(again.stdout)
    assert d["runs"] == 8 and d["runs_new"] == 8 - len(kept)
    assert sum(row["runs"] for row in d["scenarios"]) == 8
    all_ok = all(r["run"]["success"] for r in records)
    assert again.returncode == (0 if all_ok else 1) and d["success"] is all_ok


def fake_line(task, **run) -> str:
    """A results-file line for `task` (the file's format; the run holds what reading checks)."""
    return json.dumps({"key": task.key.to_json(),
                       "run": {"scenario": task.scenario.name, "seed": task.seed, **run}})


def test_a_cut_last_line_is_dropped_and_a_whole_one_kept(tmp_path):
    tasks = base_tasks()
    f = tmp_path / "cut.jsonl"
    whole = fake_line(tasks[0]) + "\n" + fake_line(tasks[1]) + "\n"
    cut = fake_line(tasks[2])[:57]
    f.write_text(whole + cut)
    assert repair_cut_tail(f) == len(cut)
    assert f.read_text() == whole
    assert repair_cut_tail(f) == 0 and f.read_text() == whole
    f.write_text(whole + fake_line(tasks[2]))  # only the newline missing: the run is whole
    assert repair_cut_tail(f) == 0
    assert f.read_text() == whole + fake_line(tasks[2]) + "\n"
    f.write_text(whole + cut)
    with open_battery_file(f, tasks, resume=True) as results:
        assert results.dropped_bytes == len(cut)
        assert set(results.runs) == {tasks[0].key, tasks[1].key}


def test_an_existing_file_is_never_overwritten(tmp_path):
    f = tmp_path / "old.jsonl"
    f.write_text("precious\n")
    line = one_line_error(invoke("wall-diagonal", "--seeds", "1", "--out", str(f)))
    assert str(f) in line and "already exists" in line and "--resume" in line
    assert f.read_text() == "precious\n"


def test_a_file_is_written_by_one_battery_at_a_time(tmp_path):
    tasks = base_tasks()
    with open_battery_file(tmp_path / "one.jsonl", tasks):
        with pytest.raises(InputError, match="another battery is writing"):
            open_battery_file(tmp_path / "one.jsonl", tasks, resume=True)


@pytest.mark.parametrize("other, needle", [
    ({"seeds": 3}, "seed 2 is not among this battery's seeds 0-1"),
    ({"names": ("wall-diagonal", "t-junction")},
     "scenario 't-junction-left' is not in this battery (wall-diagonal, near-wall)"),
    ({"controller": "admittance"}, "controller 'admittance': this battery runs iwalk"),
    ({"sweep": ["clusters.c_sep=3"]}, "it ran with clusters.c_sep=3, not one of this battery's"),
    ({"duration_s": 2.0}, "it ran 2 s of simulated time, this battery runs wall-diagonal for 1 s"),
])
def test_lines_of_another_battery_are_named(tmp_path, other, needle):
    f = tmp_path / "other.jsonl"
    f.write_text("".join(fake_line(t) + "\n" for t in base_tasks(**other)))
    with pytest.raises(InputError) as err:
        read_runs(f, base_tasks())
    assert str(err.value).startswith(f"{f} line ")
    assert needle in str(err.value) and "from another battery" in str(err.value)


def test_bad_lines_are_named_by_file_and_line(tmp_path):
    tasks = base_tasks()
    f = tmp_path / "bad.jsonl"
    f.write_text(fake_line(tasks[0]) + "\nnot json\n")
    with pytest.raises(InputError, match=r"bad.jsonl line 2: not a JSON line"):
        read_runs(f, tasks)
    f.write_text(fake_line(tasks[0]) + "\n" + fake_line(tasks[0]) + "\n")
    with pytest.raises(InputError, match=r"line 2: wall-diagonal seed 0 is already on line 1"):
        read_runs(f, tasks)
    f.write_text('{"key": {"scenario": "wall-diagonal"}, "run": {}}\n')
    with pytest.raises(InputError, match=r"line 1: the key has no valid 'seed'"):
        read_runs(f, tasks)
    r = invoke("wall-diagonal", "near-wall", "--seeds", "2", "--duration", "1",
               "--out", str(f), "--resume")
    assert "bad.jsonl line 1" in one_line_error(r)


# -- sweeps --------------------------------------------------------------------------------------

def test_sweep_values_split_and_read_as_yaml():
    assert split_values("1.2, 1.5,2") == ["1.2", "1.5", "2"]
    assert split_values("[2.0, 4.0],[3, 6]") == ["[2.0, 4.0]", "[3, 6]"]
    (axis,) = parse_sweep(["voting.lead_ratio=1.2,1e-3,2"])
    assert axis.key == "voting.lead_ratio" and axis.values == (1.2, 1e-3, 2)
    with pytest.raises(InputError, match="given twice"):
        parse_sweep(["clusters.c_sep=2", "clusters.c_sep=3"])


def test_sweep_is_the_cross_product_of_validated_settings():
    settings = sweep_settings(parse_sweep(["voting.lead_ratio=1.2,1.5,2",
                                           "clusters.c_sep=2,3"]), WalkerConfig())
    assert [s.values for s in settings] == [
        (("voting.lead_ratio", r), ("clusters.c_sep", c))
        for r in (1.2, 1.5, 2.0) for c in (2, 3)]
    assert all(s.config.voting.lead_ratio == s.values[0][1] for s in settings)
    assert all(s.config.clusters.c_sep == s.values[1][1] for s in settings)
    assert isinstance(settings[-1].values[0][1], float)  # 2 given, 2.0 held
    assert settings[0].label == "voting.lead_ratio=1.2 clusters.c_sep=2"
    (radii,) = sweep_settings(parse_sweep(["bundle.radii_m=[1.5, 3]"]), WalkerConfig())
    assert radii.config.bundle.radii_m == (1.5, 3.0)
    with pytest.raises(InputError, match="the value 2.0 is given twice"):
        sweep_settings(parse_sweep(["voting.lead_ratio=2,2.0"]), WalkerConfig())
    with pytest.raises(ConfigError, match="voting is a section"):
        sweep_settings(parse_sweep(["voting=1"]), WalkerConfig())


@pytest.mark.parametrize("sweep, needles", [
    ("voting.lead_rato=1.2,1.5", ("unknown key 'lead_rato'", "did you mean 'lead_ratio'")),
    ("votng.lead_ratio=1.2", ("unknown key 'votng'", "did you mean 'voting'")),
    ("clusters.c_sep=2,two", ("clusters.c_sep: expected int, got 'two'",)),
    ("voting.lead_ratio=1.5,0.5", ("voting.lead_ratio must be >= 1, got 0.5",)),
    ("voting.lead_ratio", ("expected KEY=V1,V2,...",)),
])
def test_bad_sweeps_are_refused_before_anything_runs(tmp_path, sweep, needles):
    out = tmp_path / "never.jsonl"
    line = one_line_error(invoke("wall-diagonal", "--sweep", sweep, "--out", str(out)))
    assert "--sweep" in line and all(n in line for n in needles), line
    assert not out.exists()


def test_a_sweep_runs_every_setting_and_reports_each(tmp_path):
    out = tmp_path / "sweep.jsonl"
    r = invoke("forward-medium", "--seeds", "1", "--duration", "2.5", "--jobs", "2",
               "--sweep", "limits.u_max_mps=0.1,1.0", "--out", str(out), "--json")
    assert r.exit_code in (0, 1), r.stderr
    d = json.loads(r.stdout)
    assert "scenarios" not in d  # rows live under their setting
    assert [s["setting"] for s in d["settings"]] == [{"limits.u_max_mps": 0.1},
                                                     {"limits.u_max_mps": 1.0}]
    assert [s["label"] for s in d["settings"]] == ["limits.u_max_mps=0.1",
                                                   "limits.u_max_mps=1.0"]
    assert all(s["scenarios"][0]["runs"] == 1 for s in d["settings"])
    runs = {json.loads(line)["key"]["setting"]["limits.u_max_mps"]: json.loads(line)["run"]
            for line in out.read_text().splitlines()}
    # Each setting reached its run: the speed cap shows in the distance walked.
    assert runs[0.1]["distance_m"] < 0.6 * runs[1.0]["distance_m"]
    table = invoke("forward-medium", "--seeds", "1", "--duration", "2.5",
                   "--sweep", "limits.u_max_mps=0.1,1.0", "--out", str(out), "--resume")
    assert "2 of 2 runs already done; nothing left to run" in table.stderr
    assert "sweep: 2 settings x 1 scenarios x 1 seeds" in table.stdout
    assert "limits.u_max_mps=0.1: 1 scenarios x 1 seeds" in table.stdout
