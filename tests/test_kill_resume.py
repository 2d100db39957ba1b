"""Kill -9 at random points of simulate.py, fit_surrogate.py and train.py, then run again.

For each app, one uninterrupted run gives the reference artifact and its timeline: its m
atomic writes into the cache or the run folder split it into the states 0..m of its files on
disk. Three fresh runs are then killed with SIGKILL at seeded random points, one in each
third of that sequence of states (a random state, then a uniform point of its time span, timed
from the write that opens it: in wall time most of a tiny run is start-up, during which the
files do not change). After each kill the files left are checked: any finished artifact is
the reference one (never a partial file under a final name), any checkpoint loads. The same
command then runs again; it must say that it resumes from the state the kill left and end
with the reference artifact, equal bit for bit except the wall-clock fields (seconds, frames
per second, peak memory) and the cache paths, which no two runs share.

Every run is the app's command line (its script and Hydra overrides, in its own process, each
with its own ``TORCHDH_CACHE`` and ``hydra.run.dir``). The processes are forked from one helper
interpreter that has already imported torch, tensordict, torchrl, hydra, pvlib and scipy and
calibrated the default synthetic weather (cached per process): a plain ``python train.py`` on
the tiny config below takes 9-10 s of CPU here, 4 s forked, and this file makes 23 runs
(test_train.py kills one plain process). An audit hook in each run reports its
renames into place as they happen: the helper times the kills from them, and the test sees
that a resumed dataset build does not simulate its finished chunks again.
"""

from __future__ import annotations

import csv
import io
import json
import math
import random
import shutil
import subprocess
import sys
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import pytest
import torch
from tiny import TINY_RUN

ROOT = Path(__file__).resolve().parents[1]

#: The forking helper. It reads one JSON request per line and forks the app run; the child
#: reports each rename into the request's folders (an atomic write) through a pipe, as it
#: happens. With ``kill_after_write`` = i, the helper kills the child ``kill_delay`` seconds
#: after its i-th such write (after its start for i = 0). It answers with what happened.
_HELPER = r"""
import json, os, signal, sys, time
import torch, tensordict, torchrl, torchrl.envs, torchrl.collectors, hydra, omegaconf, pvlib, scipy.stats  # noqa
root = sys.argv[1]
sys.path.insert(0, root)
try:  # the synthetic weather's calibration for the default weather config (cached per process: 4 s a run)
    from torchdh.weather.synthetic import calibrate
    calibrate()
    warm = True
except Exception:  # moved or renamed: every run calibrates for itself
    warm = False
print(json.dumps({"ready": True, "calibration_cached": warm}), flush=True)
for line in sys.stdin:
    req = json.loads(line)
    folders = tuple(req["folders"])
    read_end, write_end = os.pipe()
    start = time.monotonic()
    pid = os.fork()
    if pid == 0:
        code = 1
        try:
            os.close(read_end)

            def report_write(event, args):
                if event == "os.rename":
                    path = os.fspath(args[1])
                    if path.startswith(folders) and "/.hydra/" not in path:
                        os.write(write_end, (json.dumps([time.monotonic() - start, path]) + "\n").encode())

            log = os.open(req["log"], os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
            os.dup2(log, 1)
            os.dup2(log, 2)
            os.dup2(os.open(os.devnull, os.O_RDONLY), 0)
            sys.stdout.reconfigure(line_buffering=True)
            os.chdir(root)
            os.environ.update(req["env"])
            sys.argv = [req["script"], *req["args"]]
            sys.addaudithook(report_write)
            import runpy
            try:
                runpy.run_path(os.path.join(root, req["script"]), run_name="__main__")
                code = 0
            except SystemExit as exc:
                code = exc.code if isinstance(exc.code, int) else int(exc.code is not None)
        except BaseException:
            import traceback
            traceback.print_exc()
        finally:
            sys.stdout.flush()
            sys.stderr.flush()
            os._exit(code)
    os.close(write_end)
    os.set_blocking(read_end, False)
    writes, pending, killed, status = [], b"", False, None
    after, delay = req["kill_after_write"], req["kill_delay"]
    deadline = start + delay if after == 0 else None
    while True:
        try:
            pending += os.read(read_end, 1 << 16)
        except BlockingIOError:
            pass
        *lines, pending = pending.split(b"\n")
        writes += [json.loads(x) for x in lines]
        if after is not None and deadline is None and len(writes) >= after:
            deadline = start + writes[after - 1][0] + delay
        done, status = os.waitpid(pid, os.WNOHANG)
        if done:
            break
        if deadline is not None and time.monotonic() >= deadline:
            os.kill(pid, signal.SIGKILL)
            os.waitpid(pid, 0)
            killed = True
            break
        time.sleep(0.001)
    seconds = time.monotonic() - start
    os.set_blocking(read_end, True)
    rest = pending + b"".join(iter(lambda: os.read(read_end, 1 << 16), b""))
    writes += [json.loads(x) for x in rest.split(b"\n") if x]
    os.close(read_end)
    rc = None if killed else os.waitstatus_to_exitcode(status)
    print(json.dumps({"killed": killed, "rc": rc, "seconds": seconds, "writes": writes}), flush=True)
"""

#: Wall-clock fields and paths (cache, run folder, log folder): the only things two runs of one config may differ in.
UNCOMPARED = {
    "build_seconds",
    "seconds",
    "train_seconds",
    "eval_seconds",
    "fit_seconds",
    "wall_seconds",
    "frames_per_second",
    "peak_rss_mb",
    "elapsed_s",
    "dataset_path",
    "checkpoint",
    "log_dir",
}

DATA = ["weather.n_hours=240", "dataset.n_series=6", "dataset.chunk_size=1"]
SURROGATE = [
    "surrogate.fit.max_epochs=6",
    "surrogate.fit.steps_per_epoch=4",
    "surrogate.fit.seq_len=160",
    "surrogate.fit.batch_size=8",
    "surrogate.fit.val_windows=32",
    "surrogate.eval.holdout.seasons=1",
]
SIMULATE = [*DATA, "progress=false"]
FIT = [*DATA, *SURROGATE, "progress=false"]
TRAIN = [
    *(a for a in TINY_RUN if not a.startswith(("dataset.", "surrogate.", "weather."))),
    *DATA,
    *SURROGATE,
    "train.num_envs=2",
    "train.episodes=6",
    "agent.learning_starts=20",
    "agent.target_update_interval=20",
    "evaluate=false",
    "figures=false",
    "resume=true",
]  # one command line for every run of train.py


class Runner:
    """Runs an app's command line in a process forked by the helper, optionally killing it."""

    def __init__(self, proc: subprocess.Popen):
        self.proc = proc

    def __call__(
        self,
        script: str,
        args: list[str],
        cache: Path,
        run_dir: Path,
        log: Path,
        kill_after_write: int | None = None,
        kill_delay: float = 0.0,
    ) -> dict[str, Any]:
        """Run ``script args`` with its own cache and run folder; the reply holds its writes and log."""
        request = {
            "script": script,
            "args": [*args, f"hydra.run.dir={run_dir}"],
            "env": {"TORCHDH_CACHE": str(cache)},
            "folders": [f"{cache}/", f"{run_dir}/"],
            "log": str(log),
            "kill_after_write": kill_after_write,
            "kill_delay": kill_delay,
        }
        log.parent.mkdir(parents=True, exist_ok=True)
        self.proc.stdin.write(json.dumps(request) + "\n")
        self.proc.stdin.flush()
        reply = json.loads(self.proc.stdout.readline())
        reply["log"] = log.read_text() if log.exists() else ""
        if not reply["killed"]:
            assert reply["rc"] == 0, f"{script} {' '.join(args)} failed:\n{reply['log'][-4000:]}"
        return reply


@pytest.fixture(scope="module")
def run() -> Runner:
    proc = subprocess.Popen(
        [sys.executable, "-c", _HELPER, str(ROOT)],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
        cwd=ROOT,
    )
    ready = json.loads(proc.stdout.readline())
    assert ready["ready"]
    print(f"helper ready, weather calibration cached before the forks: {ready['calibration_cached']}")
    yield Runner(proc)
    proc.kill()  # it holds no state; its interpreter's shutdown takes seconds
    proc.wait(timeout=60)


def assert_same(a: Any, b: Any, where: str = "") -> None:
    """``a == b`` recursively, tensors bit for bit, ignoring the keys in :data:`UNCOMPARED`."""
    if isinstance(a, Mapping):

        def kept(d):  # a logger's scalar is keyed by its path, e.g. "train/frames_per_second"
            return {k for k in d if str(k).rsplit("/", 1)[-1] not in UNCOMPARED}

        assert isinstance(b, Mapping) and kept(a) == kept(b), where
        for key in kept(a):
            assert_same(a[key], b[key], f"{where}/{key}")
    elif isinstance(a, (list, tuple)):
        assert type(a) is type(b) and len(a) == len(b), where
        for i, (x, y) in enumerate(zip(a, b)):
            assert_same(x, y, f"{where}[{i}]")
    elif isinstance(a, torch.Tensor):
        assert isinstance(b, torch.Tensor) and a.dtype == b.dtype and a.shape == b.shape, where
        assert torch.equal(a, b), f"{where}: tensors differ"
    elif isinstance(a, float) and math.isnan(a):
        assert isinstance(b, float) and math.isnan(b), f"{where}: nan != {b!r}"
    else:
        assert a == b, f"{where}: {a!r} != {b!r}"


def _read(path: Path) -> Any:
    """A file's content for :func:`assert_same`: JSON, CSV rows, torch objects, else the bytes."""
    if path.suffix == ".json":
        return json.loads(path.read_text())
    if path.suffix == ".csv":
        return list(csv.DictReader(io.StringIO(path.read_text())))
    if path.suffix == ".pt":
        return torch.load(path, weights_only=False)
    return path.read_bytes()


def assert_same_files(ref: Path | None, got: Path | None) -> None:
    """The files under folder (or file) ``ref`` and ``got``: the same names, the same content."""
    assert ref is not None and ref.exists(), f"reference {ref} is missing: nothing to compare {got} with"
    assert got is not None and got.exists(), f"{got} is missing"
    if ref.is_file():
        assert_same(_read(ref), _read(got), str(got))
        return
    names = sorted(p.relative_to(ref) for p in ref.rglob("*") if p.is_file())
    assert names == sorted(p.relative_to(got) for p in got.rglob("*") if p.is_file()), got
    for name in names:
        assert_same(_read(ref / name), _read(got / name), str(got / name))


def test_assert_same_files_fails_on_a_missing_file(tmp_path):
    (tmp_path / "ref").mkdir()
    (tmp_path / "ref" / "a.json").write_text("{}")
    (tmp_path / "got").mkdir()
    with pytest.raises(AssertionError):
        assert_same_files(tmp_path / "missing", tmp_path / "got")  # no reference: nothing was compared
    with pytest.raises(AssertionError):
        assert_same_files(tmp_path / "ref", tmp_path / "got")  # the reference's file is absent from got
    (tmp_path / "got" / "a.json").write_text("{}")
    assert_same_files(tmp_path / "ref", tmp_path / "got")


def artifact_dir(cache: Path, kind: str) -> Path | None:
    """The one finished cache entry of ``kind`` (datasets, surrogates) in ``cache``, if any."""
    found = [p for p in (cache / kind).glob("*") if p.is_dir() and not p.name.startswith(".") and "." not in p.name]
    assert len(found) <= 1, found
    return found[0] if found else None


def kill_point(app: str, k: int, reference: Mapping[str, Any]) -> tuple[int, float, int]:
    """The k-th (of three) seeded random kill point of ``app`` in the timeline of the ``reference`` run.

    The run's m atomic writes split it into states 0..m (state i: i writes done, from the i-th
    write to the next); the last one (all written, the process exits) lasts milliseconds and
    is left out. Kill k lands at a uniform point of the span of a random state from the k-th
    third of states 0..m-1. Returns (state i, seconds after the i-th write, m).
    """
    times = [0.0, *(t for t, _ in reference["writes"])]
    n_states = len(times) - 1
    rng = random.Random(f"kill-resume-{app}-{k}")
    state = rng.choice(range(k * n_states // 3, (k + 1) * n_states // 3))
    return state, rng.random() * (times[state + 1] - times[state]), n_states


def killed_run(
    run: Runner,
    app: str,
    k: int,
    args: list[str],
    cache: Path,
    run_dir: Path,
    reference: Mapping[str, Any],
    seed: Path | None = None,
    kinds: tuple[str, ...] = (),
) -> None:
    """Run ``app`` with a fresh cache (the ``kinds`` of cache ``seed``) and kill it at :func:`kill_point` k."""
    if seed is not None:
        _copy_cache(seed, cache, kinds)
    state, delay, n_writes = kill_point(app, k, reference["reply"])
    reply = run(app, args, cache, run_dir, run_dir.with_suffix(".killed.log"), kill_after_write=state, kill_delay=delay)
    print(
        f"{app}: kill {k}: {delay:.3f} s after write {state} of {n_writes} (reference run: "
        f"{reference['reply']['seconds']:.2f} s), at {reply['seconds']:.2f} s: "
        f"{'killed' if reply['killed'] else 'it had finished'}"
    )
    assert reply["killed"], f"{app} finished before its kill point"


def _copy_cache(src: Path, dst: Path, kinds: tuple[str, ...]) -> Path:
    for kind in kinds:
        shutil.copytree(src / kind, dst / kind, ignore=shutil.ignore_patterns("*.lock"))
    return dst


def _reference(
    run: Runner, app: str, args: list[str], base: Path, seed: Path | None = None, kinds: tuple[str, ...] = ()
) -> dict[str, Any]:
    """The uninterrupted run of ``app`` in ``base`` (cache: the ``kinds`` of cache ``seed``): folders and timeline."""
    cache = _copy_cache(seed, base / "cache", kinds) if seed is not None else base / "cache"
    reply = run(app, args, cache, base / "run", base / "run.log")
    return {"cache": cache, "run_dir": base / "run", "reply": reply}


# -- simulate.py ------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def simulated(run, tmp_path_factory) -> dict[str, Any]:
    """The uninterrupted simulate.py run (its cache holds the dataset)."""
    return _reference(run, "simulate.py", SIMULATE, tmp_path_factory.mktemp("simulate-reference"))


def test_simulate_killed_resumes_to_the_same_dataset(run, simulated, tmp_path):
    reference = artifact_dir(simulated["cache"], "datasets")
    summary = simulated["run_dir"] / "dataset_summary.json"
    reused = []
    for k in range(3):
        cache, run_dir = tmp_path / f"cache{k}", tmp_path / f"run{k}"
        killed_run(run, "simulate.py", k, SIMULATE, cache, run_dir, simulated)
        final = artifact_dir(cache, "datasets")
        if final is not None:  # the kill came after the rename into place: it must be whole
            assert_same_files(reference, final)
        if (run_dir / "dataset_summary.json").exists():
            assert final is not None
            assert_same_files(summary, run_dir / "dataset_summary.json")
        partial = cache / "datasets" / f"{reference.name}.partial"
        finished = {p.name for p in partial.glob("chunk_*.pt")} if final is None else set()
        for name in finished:
            torch.load(partial / name, weights_only=False)  # a chunk under its final name is whole
        reply = run("simulate.py", SIMULATE, cache, run_dir, tmp_path / f"resume{k}.log")
        redone = {Path(p).name for _, p in reply["writes"] if Path(p).parent == partial}
        assert not finished & redone, f"the resumed build simulated its finished chunks {finished & redone} again"
        reused.append(len(finished))
        assert_same_files(reference, artifact_dir(cache, "datasets"))
        assert_same_files(summary, run_dir / "dataset_summary.json")
    print(f"simulate.py: finished chunks reused after each kill: {reused}")
    assert any(reused), "no kill interrupted the build after a finished chunk: nothing was resumed"


# -- fit_surrogate.py -------------------------------------------------------------------------


@pytest.fixture(scope="module")
def fitted(run, simulated, tmp_path_factory) -> dict[str, Any]:
    """The uninterrupted fit_surrogate.py run on the simulated dataset (its cache holds both)."""
    return _reference(
        run, "fit_surrogate.py", FIT, tmp_path_factory.mktemp("fit-reference"), simulated["cache"], ("datasets",)
    )


def test_fit_surrogate_killed_resumes_to_the_same_checkpoint(run, simulated, fitted, tmp_path):
    reference = artifact_dir(fitted["cache"], "surrogates")
    resumed_epochs = []
    for k in range(3):
        cache, run_dir = tmp_path / f"cache{k}", tmp_path / f"run{k}"
        killed_run(run, "fit_surrogate.py", k, FIT, cache, run_dir, fitted, simulated["cache"], ("datasets",))
        final = artifact_dir(cache, "surrogates")
        if final is not None:
            assert_same_files(reference, final)
        if (run_dir / "surrogate.json").exists():
            assert_same_files(fitted["run_dir"] / "surrogate.json", run_dir / "surrogate.json")
        work = cache / "surrogates" / f"{reference.name}.work" / "checkpoint.pt"
        state = torch.load(work, weights_only=True)["state"] if final is None and work.exists() else None
        reply = run("fit_surrogate.py", FIT, cache, run_dir, tmp_path / f"resume{k}.log")
        if state is not None:
            assert f"resumed surrogate fit from {work} at epoch {state['epoch']}" in reply["log"]
            resumed_epochs.append(state["epoch"])
        assert_same_files(reference, artifact_dir(cache, "surrogates"))
        for name in ("surrogate.json", "losses.csv"):
            assert_same_files(fitted["run_dir"] / name, run_dir / name)
    print(f"fit_surrogate.py: resumed at epochs {resumed_epochs}")
    assert resumed_epochs, "no kill interrupted the fit after a checkpoint: nothing was resumed"


def test_fit_surrogate_killed_between_its_last_checkpoint_and_log(run, simulated, fitted, tmp_path):
    """The state a kill between the last epoch's checkpoint and its CSV row leaves; the resumed fit mends the CSV."""
    writes = [Path(p) for _, p in fitted["reply"]["writes"]]
    last_epoch_write = max(i for i, p in enumerate(writes) if p.parent.suffix == ".work")
    cache, run_dir = tmp_path / "cache", tmp_path / "run"
    _copy_cache(simulated["cache"], cache, ("datasets",))
    reply = run(
        "fit_surrogate.py",
        FIT,
        cache,
        run_dir,
        tmp_path / "killed.log",
        kill_after_write=last_epoch_write + 1,
        kill_delay=0.0,
    )  # after the last epoch's checkpoint and CSV, before the surrogate is in place
    assert reply["killed"] and artifact_dir(cache, "surrogates") is None
    work_csv = cache / "surrogates" / f"{artifact_dir(fitted['cache'], 'surrogates').name}.work" / "losses.csv"
    rows = work_csv.read_text().splitlines()
    work_csv.write_text("\n".join(rows[:-1]) + "\n")  # the CSV as the epoch before left it
    run("fit_surrogate.py", FIT, cache, run_dir, tmp_path / "resume.log")
    assert_same_files(artifact_dir(fitted["cache"], "surrogates"), artifact_dir(cache, "surrogates"))


# -- train.py ---------------------------------------------------------------------------------


def test_train_killed_resumes_to_the_same_agent(run, fitted, tmp_path):
    kinds = ("datasets", "surrogates")
    trained = _reference(run, "train.py", TRAIN, tmp_path / "reference", fitted["cache"], kinds)
    made = sorted(p.name for p in (trained["cache"] / "surrogates").iterdir())
    assert made == sorted(p.name for p in (fitted["cache"] / "surrogates").iterdir() if p.suffix != ".lock"), (
        "train.py fitted another surrogate: its config no longer matches fit_surrogate.py's"
    )
    baseline = next((trained["cache"] / "baselines").rglob("*.json"))
    resumed_frames = []
    for k in range(3):
        cache, run_dir = tmp_path / f"cache{k}", tmp_path / f"run{k}"
        killed_run(run, "train.py", k, TRAIN, cache, run_dir, trained, fitted["cache"], kinds)
        fitted_baseline = cache / baseline.relative_to(trained["cache"])
        if fitted_baseline.exists():
            assert_same_files(baseline, fitted_baseline)
        for name in ("agent.pt", "results.json"):
            if (run_dir / name).exists():
                assert_same_files(trained["run_dir"] / name, run_dir / name)
        checkpoint = run_dir / "checkpoint.pt"
        frames = torch.load(checkpoint, weights_only=False)["state"]["frames"] if checkpoint.exists() else None
        reply = run("train.py", TRAIN, cache, run_dir, tmp_path / f"resume{k}.log")
        if frames is not None:
            assert f"resuming {run_dir} at frame {frames:,}" in reply["log"]
            resumed_frames.append(frames)
        assert_same_files(baseline, fitted_baseline)
        for name in ("agent.pt", "results.json", "train_log.csv", "checkpoint.pt"):
            assert_same_files(trained["run_dir"] / name, run_dir / name)
    print(f"train.py: resumed at frames {resumed_frames}")
    assert resumed_frames, "no kill interrupted the training after a checkpoint: nothing was resumed"
